"""The configuration layer.

The YAML schema, its parsing with named errors, and the builders of systems, plants and
closed loops from it.  Imports :mod:`coopctl.sim` and below.
"""
