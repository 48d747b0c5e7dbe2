"""Median time of direct and inverse dynamics against the Pinocchio KKT reference.

Run: ``.venv/bin/python benchmarks/bench_dynamics.py`` (from the repository root).
Each figure is the median over ``--repeats`` runs of ``--number`` calls at
one fixed random state; the reference (tests/reference: one Pinocchio tree
with loop closures, KKT solve) is timed in the same run on the same state.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402
from benchmarks._timing import median_us  # noqa: E402
from tests.reference.closed_chain import ReferenceChain  # noqa: E402


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--number", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    rows = []
    for name in ("paper_rigid", "ur5_pair_rigid"):
        path = ROOT / "configs" / f"{name}.yaml"
        system = coopctl.load_system(path)
        ref = ReferenceChain(yaml.safe_load(path.read_text()), path.parent)
        rng = np.random.default_rng(0)
        state = system.state_at(system.nominal_pose, 0.3 * rng.normal(size=system.dim))
        tau = 10 * rng.normal(size=system.n_actuated)
        acc = rng.normal(size=system.dim)
        dd = median_us(lambda s=system, st=state, t=tau: s.direct_dynamics(st, t),
                       args.number, args.repeats)
        inv = median_us(lambda s=system, st=state, a=acc: s.inverse_dynamics(st, a),
                        args.number, args.repeats)
        kkt = median_us(lambda r=ref, st=state, t=tau: r.solve(
            st.rotation, st.position, st.twist, list(st.arm_q), list(st.arm_qd), t),
            args.number, args.repeats)
        rows.append((name, dd, inv, kkt))
    print("| config | direct_dynamics [us] | inverse_dynamics [us] | "
          "Pinocchio KKT reference [us] | direct / reference |")
    print("|---|---|---|---|---|")
    for name, dd, inv, kkt in rows:
        print(f"| {name} | {dd:.1f} | {inv:.1f} | {kkt:.1f} | {dd / kkt:.2f} |")


if __name__ == "__main__":
    main()
