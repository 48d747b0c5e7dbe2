"""Every shipped config's system: its object class and the rank of W_s.

Shows `coopctl.load_system` and `CooperativeSystem.classify`: the system Jacobian
W_s ((d + N) x a) at the nominal state, its rank and condition number, and the class
it gives (a > d + N rigid, a = d + N articulated, a < d + N flexible).
Takes about 3 s (the UR5 configs read their URDFs).
Run: .venv/bin/python examples/system_class.py
"""

from pathlib import Path

import coopctl

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

for path in sorted(CONFIGS.glob("*.yaml")):
    system = coopctl.load_system(path)
    object_class, rank, cond = system.classify()   # at the nominal state
    w_s = system.terms(system.nominal_state).W_s
    print(f"{path.stem:20s} {object_class:12s} W_s {w_s.shape[0]} x {w_s.shape[1]}, "
          f"rank {rank}, cond {cond:.4g}  (d = {system.dim}, N = {system.n_elastic}, "
          f"a = {system.n_actuated})")
