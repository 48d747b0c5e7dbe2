"""The control layer.

References, the torque-distribution QP, LQR design and the per-class controllers.
Imports only :mod:`coopctl.model` and :mod:`coopctl.errors`.
"""
