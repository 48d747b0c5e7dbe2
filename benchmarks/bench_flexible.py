"""Direct dynamics of paper_flexible against Pinocchio's constrained dynamics of a lumped strip.

Run: ``.venv/bin/python benchmarks/bench_flexible.py`` (repository root).

coopctl: ``direct_dynamics`` of paper_flexible with N = 4, 22 and 60 elastic
coordinates (free-free, the paper's basis, and Craig-Bampton), at one state.
Peer, same run: ``pinocchio.constraintDynamics`` (C++, proximal solver) on the
strip as K rigid segments with revolute springs (tests/reference/deformable.py)
held by the same arms, loop closures as 6-D rigid constraints.  Accuracy of each
model: the worst relative error of its lowest 3 closed-chain frequencies against
the converged FE value (all 120 coordinates of the 40-element mesh).
Each time is the median over ``--repeats`` runs of ``--number`` calls.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402
from benchmarks._constrained_peer import loop_constraints  # noqa: E402
from benchmarks._timing import median_us  # noqa: E402
from tests.reference.deformable import DeformableReference  # noqa: E402


class LumpedPeer:
    """pinocchio.constraintDynamics on the K-segment strip with loop closures."""

    def __init__(self, cfg: dict, segments: int, state: coopctl.SystemState) -> None:
        ref = DeformableReference(cfg, segments=segments)
        self.ref = ref
        model = ref.model
        self.models, self.data, self.datas, self.prox = loop_constraints(
            model, ref.arm_grasp, ref.obj_grasp)
        pose = np.array([state.position[0], state.position[1],
                         np.arctan2(state.rotation[1, 0], state.rotation[0, 0])])
        self.q = ref.configuration(list(state.arm_q), pose)
        self.v = np.zeros(model.nv)
        self.act = np.flatnonzero(np.array(ref.actuated + [False] * (model.nv - ref.n_arm)))

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        gen = -self.ref.stiffness @ self.q
        gen[self.act] += tau
        return np.asarray(pin.constraintDynamics(self.ref.model, self.data, self.q, self.v,
                                                 gen, self.models, self.datas, self.prox))


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--number", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=11)
    args = parser.parse_args()
    path = ROOT / "configs" / "paper_flexible.yaml"
    base = yaml.safe_load(path.read_text())

    def system(basis: str, count: int) -> coopctl.CooperativeSystem:
        cfg = copy.deepcopy(base)
        cfg["object"]["modes"] = {"basis": basis, "count": count}
        return coopctl.build_system(coopctl.parse_config(cfg), path.parent)

    converged = system("free_free", 120).natural_frequencies()[:3]
    rng = np.random.default_rng(0)
    tau = 10 * rng.normal(size=3)
    rows = []
    for basis in ("free_free", "craig_bampton"):
        for n in (4, 22, 60):
            s = system(basis, n)
            st = s.nominal_state
            err = float(np.max(np.abs(s.natural_frequencies()[:3] - converged) / converged))
            t = median_us(lambda s=s, st=st: s.direct_dynamics(st, tau), args.number,
                          args.repeats)
            rows.append((f"coopctl {basis}, N = {n}", t, err))
    nominal = system("free_free", 22).nominal_state
    peers = {}
    for k in (20, 40, 160, 320):
        peer = LumpedPeer(base, k, nominal)
        f = peer.ref.natural_frequencies(peer.q)[:3]
        err = float(np.max(np.abs(f - converged) / converged))
        # The C++ solver agrees with the reference's dense KKT solve.
        kkt = peer.ref.solve(peer.q, peer.v, tau)
        acc = peer(tau)
        offs = np.cumsum([0, *peer.ref.arm_nv])
        dev = max(float(np.abs(acc[offs[i]:offs[i + 1]] - kkt.joint_accelerations[i]).max())
                  for i in range(2))
        t = median_us(lambda p=peer: p(tau), args.number, args.repeats)
        peers[k] = t
        rows.append((f"Pinocchio constraintDynamics, K = {k} segments (vs KKT {dev:.1e})",
                     t, err))
    print("| model | direct dynamics [us] | worst error, lowest 3 closed-chain frequencies |")
    print("|---|---|---|")
    for name, t, err in rows:
        print(f"| {name} | {t:.1f} | {100 * err:.2f} % |")
    ff22 = next(t for name, t, _ in rows if name == "coopctl free_free, N = 22")
    cb22 = next(t for name, t, _ in rows if name == "coopctl craig_bampton, N = 22")
    print(f"\nratio coopctl (N = 22) / lumped K = 320 (first under 1 %): free-free "
          f"{ff22 / peers[320]:.2f}, Craig-Bampton {cb22 / peers[320]:.2f}")


if __name__ == "__main__":
    main()
