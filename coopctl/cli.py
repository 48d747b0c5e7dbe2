"""The ``coopctl`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from .config import load_system
from .errors import CoopctlError
from .system import CooperativeSystem

_CLASS_TEXT = {
    "rigid": "redundant actuation (a > d + N): torques split into object motion and "
    "internal wrenches in null(W_s)",
    "articulated": "W_s square and full rank (a = d + N): rigid and elastic accelerations "
    "are both imposed",
    "flexible": "fewer actuators than coordinates (a < d + N): two-step solution, "
    "the elastic part can only be damped",
}


def describe(system: CooperativeSystem) -> str:
    """A human-readable summary of the system at its nominal configuration."""
    st = system.nominal_state
    tm = system.terms(st)
    cls, rank, cond = system.classify(st)
    lines = [f"system      {system.name}",
             "task        " + ("planar (d = 3: x, y, rot z)" if system.dim == 3
                                  else "spatial (d = 6)"),
             f"object      {type(system.obj).__name__}, N = {system.n_elastic} elastic coordinates",
             "arms"]
    for k, arm in enumerate(system.arms):
        g = system.grasps[k]
        joints = ", ".join(
            f"{n}{'' if a else ' (passive)'}" for n, a in zip(arm.joint_names, arm.actuated,
                                                              strict=True))
        lines.append(f"  {arm.name:<10} {arm.n_joints} joints [{joints}]")
        lines.append(f"  {'':<10} grasp {g.kind if isinstance(g.kind, str) else '+'.join(g.kind)}"
                     f" (c = {g.n_components}) at {np.round(g.position, 4).tolist()} m in R_p")
        lines.append(f"  {'':<10} nominal q = {np.round(st.arm_q[k], 4).tolist()}")
    rows, a = tm.W_s.shape
    lines += [
        f"W_s         {rows} x {a}, rank {rank}, condition number {cond:.4g}",
        f"class       {cls}: {_CLASS_TEXT[cls]}",
    ]
    if cls == "rigid" and system.n_elastic == 0:
        lines.append(f"internal    {', '.join(system.internal_basis(st).names)}")
    if system.n_elastic:
        free = system.natural_frequencies(st)[:6]
        locked = system.natural_frequencies(st, locked=True)[:6]
        lines.append("frequencies " + ", ".join(f"{f:.4g}" for f in free)
                     + " Hz (closed chain, joints free, lowest 6)")
        if locked.size:
            lines.append("            " + ", ".join(f"{f:.4g}" for f in locked)
                         + " Hz (joints locked)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``coopctl`` command."""
    parser = argparse.ArgumentParser(prog="coopctl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p_desc = sub.add_parser("describe", help="print the system of a config")
    p_desc.add_argument("config", help="path to a YAML config")
    args = parser.parse_args(argv)
    try:
        if args.command == "describe":
            print(describe(load_system(args.config)))
    except CoopctlError as exc:
        print(f"coopctl: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
