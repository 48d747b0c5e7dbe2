"""One tick of the QP torque distribution on paper_rigid (a redundantly held rigid bar).

Shows `coopctl.TorqueDistributor`: the commanded object acceleration is a hard
equality, the internal-wrench demand (a 50 N squeeze) is tracked with what is left,
within torque limits of +-100 N m.  Takes about 1 s.
Run: .venv/bin/python examples/qp_tick.py
"""

from pathlib import Path

import numpy as np

import coopctl

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

system = coopctl.load_system(CONFIGS / "paper_rigid.yaml")
state = system.nominal_state                      # at the nominal pose, at rest
lim = 100.0                                       # N m, every actuated joint
settings = coopctl.DistributionSettings(solver="proxqp", tau_min=-lim, tau_max=lim)
dist = coopctl.TorqueDistributor(system, settings)
acceleration = np.array([0.5, 0.0, 0.0])          # a* (d,)
internal_demand = np.array([50.0, 0.0, 0.0])      # squeeze, shear, bending
res = dist.solve(state, acceleration, internal_demand)
print("status", res.status)
print("tau [N m]", np.round(res.tau, 3))
print("internal wrench", dict(zip(system.internal_basis(state).names,
                                  np.round(res.internal_wrench, 6).tolist(), strict=True)))
print(f"motion residual {res.motion_residual:.1e}")
print("joints at a torque limit", res.active_torque_limits)
print(f"solve time {res.solve_time * 1e6:.0f} us")
