"""The simulation layer.

The plant (the direct model stepped in time), the closed loop and its metrics, the
linearised loop.  Imports :mod:`coopctl.control` and below.
"""
