"""Inverse dynamics, checked by direct dynamics, on a rigid and an articulated object.

Shows `CooperativeSystem.inverse_dynamics` (rigid: object acceleration plus a demanded
internal wrench in the named basis; articulated: object and elastic accelerations,
W_s square) and `direct_dynamics` of the torques it returns, which gives the demanded
accelerations and internal wrench back to round-off.  Takes about 1 s.
Run: .venv/bin/python examples/inverse_dynamics.py
"""

from pathlib import Path

import numpy as np

import coopctl

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

rigid = coopctl.load_system(CONFIGS / "paper_rigid.yaml")
state = rigid.state_at(np.array([0.6, 0.6, 0.0]), twist=np.array([0.1, 0.0, 0.2]))
acc = np.array([0.5, -0.2, 1.0])                  # Vdot_p [m/s^2, m/s^2, rad/s^2]
demand = np.array([50.0, 0.0, 0.0])               # 50 N squeeze
tau = rigid.inverse_dynamics(state, acc, internal_wrench=demand)
res = rigid.direct_dynamics(state, tau)
print("rigid tau [N m]", np.round(tau, 3))
print(f"rigid object acceleration error {np.abs(res.object_acceleration - acc).max():.1e}")
for name, value in zip(rigid.internal_basis(state).names, rigid.internal_wrench(state, tau),
                       strict=True):
    print(f"rigid internal {name} {value:.6f}")

art = coopctl.load_system(CONFIGS / "paper_articulated.yaml")
st = art.nominal_state
qdd_e = np.array([0.1, -0.1, 0.2])                # elastic accelerations (N = 3)
tau = art.inverse_dynamics(st, acc, elastic_acceleration=qdd_e)
res = art.direct_dynamics(st, tau)
err = max(np.abs(res.object_acceleration - acc).max(),
          np.abs(res.elastic_acceleration - qdd_e).max())
print(f"articulated acceleration error {err:.1e}")
