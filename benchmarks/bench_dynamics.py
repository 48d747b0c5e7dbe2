"""Median time of coopctl's direct and inverse dynamics against pinocchio.constraintDynamics.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_dynamics.py``
(from the repository root).

Timed, per config (paper_rigid, ur5_pair_rigid, three_arm_spatial), at one
seeded random moving state (seed 0: twist ``0.3 * normal(d)``, torques
``10 * normal(a)``, object acceleration ``normal(d)``):

* coopctl ``direct_dynamics(state, tau)`` with ``backend="compiled"`` (C++ core)
  and with ``backend="python"``; on the core also the call with every part of its
  result read (the parts are views of one array, made when read);
* the peer, ``pinocchio.constraintDynamics`` (C++, proximal solver) on the same
  closed chain: the tree of :class:`coopctl.testing.closed_chain.ReferenceChain`
  with one ``CONTACT_6D`` (``LOCAL``) constraint per grasp
  (``benchmarks/_constrained_peer.py``); the call alone, its ``q``, ``v`` and
  generalised force (``tau`` on the actuated arm joints, zero elsewhere)
  precomputed;
* coopctl ``inverse_dynamics(state, acc)`` on both backends.

Each figure is the median over ``--repeats`` runs of ``--number`` calls, all in
the same run.  Before timing, the peer's object acceleration (the classical
acceleration of R_p's origin, world axes, from the tree's ddq) and arm joint
accelerations are compared with ``direct_dynamics`` on both backends; the run
stops (SystemExit) if a relative deviation exceeds 1e-8.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import coopctl  # noqa: E402
from benchmarks._constrained_peer import ConstrainedPeer  # noqa: E402
from benchmarks._timing import median_us  # noqa: E402

CONFIGS = ("paper_rigid", "ur5_pair_rigid", "three_arm_spatial")
#: Configs whose peer must build; the others are skipped (and said so) if it does not.
REQUIRED = ("paper_rigid", "ur5_pair_rigid")
TOLERANCE = 1e-8


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """Return ``max|a - b| / max|b|`` (``b`` the peer's value)."""
    return float(np.abs(a - b).max() / np.abs(b).max())


def _machine() -> str:
    """Return the CPU model name and core count."""
    cpu = platform.processor()
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu or platform.machine()}, {os.cpu_count()} logical cores"


def _blas() -> str | None:
    """Return numpy's BLAS (build configuration), or None when it cannot be read."""
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    except (TypeError, KeyError):
        return None
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    return f"{blas.get('name')} {blas.get('version')} (OPENBLAS_NUM_THREADS={threads})"


def _check(name: str, systems: dict[str, coopctl.CooperativeSystem],
           states: dict[str, coopctl.SystemState], peer: ConstrainedPeer,
           tau: np.ndarray) -> str:
    """Compare the peer with direct_dynamics on both backends; return the footnote."""
    devs = {}
    for b, s in systems.items():
        q, v, gen = peer.inputs(states[b], tau)
        ddq = peer.ddq(q, v, gen)
        res = s.direct_dynamics(states[b], tau)
        dev_obj = _relative(np.asarray(res.object_acceleration),
                            peer.object_acceleration(q, v, ddq))
        dev_arm = max(_relative(np.asarray(qa), pa) for qa, pa in zip(
            res.joint_accelerations, peer.arm_accelerations(ddq), strict=True))
        devs[b] = (dev_obj, dev_arm)
        if not np.isfinite(ddq).all() or max(dev_obj, dev_arm) > TOLERANCE:
            raise SystemExit(
                f"{name}: pinocchio.constraintDynamics disagrees with direct_dynamics "
                f"(backend {b}): relative deviation {dev_obj:.2e} (object acceleration), "
                f"{dev_arm:.2e} (joint accelerations), tolerance {TOLERANCE:g}")
    return (f"{name}: constraintDynamics vs direct_dynamics, relative deviation of Vdot_p "
            f"{devs['compiled'][0]:.1e} (compiled), {devs['python'][0]:.1e} (python); of "
            f"the joint accelerations {devs['compiled'][1]:.1e}, {devs['python'][1]:.1e} "
            f"(proximal iterations: {peer.prox.iter})")


def _read(res: coopctl.DirectDynamicsResult) -> None:
    """Read every part of a direct-dynamics result (each a view made when read)."""
    res.object_acceleration, res.elastic_acceleration  # noqa: B018
    res.grasp_wrenches, res.joint_accelerations  # noqa: B018


def _time(systems: dict[str, coopctl.CooperativeSystem],
          states: dict[str, coopctl.SystemState], peer: ConstrainedPeer,
          tau: np.ndarray, acc: np.ndarray, number: int, repeats: int) -> dict[str, float]:
    """Return the medians [us] of the six timed calls, same state."""
    t = {}
    for b, s in systems.items():
        t[f"dd_{b}"] = median_us(lambda s=s, st=states[b]: s.direct_dynamics(st, tau),
                                 number, repeats)
    # The result's four parts are views made when read: the call and every part read.
    t["dd_read"] = median_us(
        lambda s=systems["compiled"], st=states["compiled"]: _read(s.direct_dynamics(st, tau)),
        number, repeats)
    # The call alone: q, v and the generalised force precomputed, arguments bound.
    q, v, gen = peer.inputs(states["compiled"], tau)
    t["peer"] = median_us(
        lambda f=pin.constraintDynamics, m=peer.ref.model, d=peer.data, cm=peer.models,
        cd=peer.datas, pr=peer.prox: f(m, d, q, v, gen, cm, cd, pr), number, repeats)
    for b, s in systems.items():
        t[f"inv_{b}"] = median_us(lambda s=s, st=states[b]: s.inverse_dynamics(st, acc),
                                  number, repeats)
    return t


def main() -> None:
    """Check the peer, time everything and print the table."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--number", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    rows, notes = [], []
    for name in CONFIGS:
        path = ROOT / "configs" / f"{name}.yaml"
        loaded = coopctl.load_system(path)
        systems = {b: dataclasses.replace(loaded, backend=b) for b in ("compiled", "python")}
        if not systems["compiled"].uses_compiled or systems["python"].uses_compiled:
            raise SystemExit(f"{name}: backend selection did not take effect")
        try:
            peer = ConstrainedPeer(yaml.safe_load(path.read_text()), path.parent,
                                   np.asarray(loaded.gravity, dtype=float))
        except (RuntimeError, ValueError) as exc:
            if name in REQUIRED:
                raise SystemExit(f"{name}: the constraintDynamics peer did not build: "
                                 f"{exc}") from exc
            notes.append(f"{name}: peer not built ({exc}); row skipped")
            continue
        rng = np.random.default_rng(0)
        twist = 0.3 * rng.normal(size=loaded.dim)
        tau = 10 * rng.normal(size=loaded.n_actuated)
        acc = rng.normal(size=loaded.dim)
        # A state belongs to the system whose state_at made it: one per backend.
        states = {b: s.state_at(s.nominal_pose, twist) for b, s in systems.items()}
        notes.append(_check(name, systems, states, peer, tau))
        rows.append((name, _time(systems, states, peer, tau, acc, args.number,
                                 args.repeats)))

    print("| config | direct, compiled [us] | the same, every part read [us] "
          "| direct, python [us] | constraintDynamics [us] "
          "| compiled / constraintDynamics | inverse compiled [us] | inverse python [us] |")
    print("|---|---|---|---|---|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t['dd_compiled']:.1f} | {t['dd_read']:.1f} | {t['dd_python']:.1f} "
              f"| {t['peer']:.1f} | {t['dd_compiled'] / t['peer']:.2f} "
              f"| {t['inv_compiled']:.1f} | {t['inv_python']:.1f} |")
    print()
    print(f"Medians of {args.repeats} runs of {args.number} calls.  Peer check (relative "
          f"deviation: max |difference| / max |peer|, tolerance {TOLERANCE:g}):")
    for note in notes:
        print(f"- {note}")
    blas = _blas()
    print(f"\nMachine: {_machine()}; Python {platform.python_version()}"
          + (f"; numpy {np.__version__} BLAS: {blas}" if blas else ""))


if __name__ == "__main__":
    main()
