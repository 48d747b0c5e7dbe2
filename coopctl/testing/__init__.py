"""Independent references of the closed chain (private; used by :mod:`coopctl.app.validation`).

Each is built from the raw YAML mapping of a config with Pinocchio and its own
kinematics, sharing no code with :class:`coopctl.CooperativeSystem`'s model:

* :mod:`.closed_chain`: rigid objects, one Pinocchio tree plus loop closures (KKT);
* :mod:`.deformable`: articulated objects and a lumped (K-segment) strip as
  Pinocchio trees of rigid bodies and spring joints (exact multibody physics);
* :mod:`.floating`: flexible and articulated objects as a floating-frame modal
  body (the paper's and Adams' flexible-body formulation), Lagrange's equations
  in minimal planar coordinates, closed to Pinocchio arms by loop constraints.
"""
