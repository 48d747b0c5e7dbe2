"""The ``coopctl`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .config import SystemConfig, build_system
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


def _slowest(poles: NDArray[np.complex128], period: float, count: int = 3) -> str:
    """The ``count`` slowest-decaying (or fastest-growing) of discrete ``poles``: their
    time constant [s] and their frequency as sampled at the control rate [Hz] (a mode
    above half the rate shows at its alias)."""
    z = poles[(np.abs(poles) > 1e-12) & (np.angle(poles) >= 0)]
    rate = -np.log(np.abs(z)) / period            # 1/s; < 0: growing
    freq = np.angle(z) / (2 * np.pi * period)
    order = np.argsort(rate)[:count]
    return ", ".join(
        (f"growing by e in {-1 / rate[k]:.3g} s" if rate[k] < 0 else f"{1 / rate[k]:.3g} s")
        + (" real" if freq[k] < 1e-9 else f" at {freq[k]:.4g} Hz") for k in order)


def _settle_text(start: float, settle: float | None) -> str:
    if not start > 0:
        return "zero at the start (no vibration to damp)"
    return "not at 1 % by the end" if settle is None else f"at 1 % from {settle:.3g} s"


def describe_loop(cfg: SystemConfig) -> str:
    """The config's closed loop linearised about its hold (:mod:`coopctl.linear_loop`):
    stability with every plant mode, the slowest poles, and the response from the
    plant's initial state over ``run.duration``; or why it does not apply.  File paths
    in ``cfg`` must be absolute (:func:`coopctl.experiment.resolve_config`)."""
    from .controller import build_closed_loop, settling_time
    from .linear_loop import close_linear_loop, linearize_loop

    setup = build_closed_loop(cfg)
    try:
        model = linearize_loop(setup)
    except CoopctlError as exc:
        return f"closed loop not linearised: {exc}"
    loop = setup.controller.flexible
    assert loop is not None
    d, h = model.dim, model.period
    lines = [f"closed loop linearised about the hold: plant {model.stiffness.shape[0]} modes, "
             f"controller {model.inner.n_elastic} coordinates, period {h * 1e3:g} ms"]
    units = ("mm", "mm", "mrad") if d == 3 else ("mm",) * 3 + ("mrad",) * 3
    for name, settings in (("with the LQR", loop.settings), ("joint PD alone", None)):
        if name == "with the LQR" and settings is None:
            continue
        closed = close_linear_loop(model, settings)
        poles = closed.poles
        rho = float(np.abs(poles).max())
        head = f"  {name:<15}  spectral radius {rho:.6f}: "
        if rho >= 1.0:
            lines.append(head + "unstable; " + _slowest(poles, h, 1))
            continue
        lines.append(head + f"stable, slowest time constant {-h / np.log(rho):.3g} s")
        lines.append(f"  {'':<15}  slowest poles (time constant, frequency as sampled at "
                     f"{1 / h:g} Hz): {_slowest(poles, h)}")
        res = closed.response(int(round(setup.duration / h)))
        peak = np.abs(res.pose_error).max(axis=0) * 1e3
        settle = settling_time(res.t, res.elastic_energy, 0.01)
        lines.append(f"  {'':<15}  from the plant's initial state over {setup.duration:g} s: "
                     "pose peak " + ", ".join(f"{p:.3g} {u}" for p, u in
                                             zip(peak, units, strict=True))
                     + "; vibration energy " + _settle_text(res.elastic_energy[0], settle))
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    """The command line's parser: one sub-command each for describe, run, validate and
    sweep."""
    parser = argparse.ArgumentParser(prog="coopctl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p_desc = sub.add_parser("describe", help="print the system of a config")
    p_desc.add_argument("config", help="path to a YAML config")
    p_desc.add_argument("--loop", action="store_true",
                        help="also the closed loop linearised about the hold (flexible class): "
                        "stability with every plant mode, damping, response")
    p_desc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        dest="overrides", help="override a config key first, as for run "
                        "(e.g. controller.lqr.pose_weight=1e4; repeatable)")
    # --- run (issue 6) ---
    p_run = sub.add_parser("run", help="run a config's closed loop into a run folder")
    p_run.add_argument("config", help="path to a YAML config")
    p_run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       dest="overrides", help="override a config key before the run, "
                       "e.g. run.duration=0.5 or arms.0.base.position=[0, 0, 0] (repeatable)")
    p_run.add_argument("--out", default=None,
                       help="run folder, new or empty (default runs/<config name>-<time>)")
    p_run.add_argument("--no-record", action="store_true",
                       help="do not write recording.rrd")
    # --- end run ---
    # --- validate / sweep (issue 6) ---
    p_val = sub.add_parser("validate", help="compare the model with an independent reference "
                           "along a simulated motion (the paper's Figs. 4-9)")
    p_val.add_argument("config", help="path to a YAML config")
    p_val.add_argument("--out", default=None,
                       help="output folder (default validation/<config name>)")
    p_val.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    p_val.add_argument("--samples", type=int, default=None,
                       help="compared states (default one every 10 ms)")
    p_swp = sub.add_parser("sweep", help="run every combination of a grid of overrides")
    p_swp.add_argument("config", help="path to a YAML config")
    p_swp.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                       help="a config key path and its values (repeat for more keys)")
    p_swp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       dest="fixed", help="an override applied to every run (repeatable)")
    p_swp.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default min(2, CPUs))")
    p_swp.add_argument("--dask", default=None, metavar="ADDRESS",
                       help="run on the Dask scheduler at ADDRESS instead")
    p_swp.add_argument("--out", default=None, help="sweep folder (default sweeps/<name>-<time>)")
    p_swp.add_argument("--no-record", action="store_true",
                       help="do not write each run's recording")
    # --- end validate / sweep ---
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``coopctl`` command."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "describe":
            from .experiment import resolve_config

            cfg = resolve_config(args.config, args.overrides)
            print(describe(build_system(cfg)))
            if args.loop:
                print(describe_loop(cfg))
        # --- run (issue 6) ---
        elif args.command == "run":
            from .experiment import format_summary, run_experiment

            summary = run_experiment(args.config, args.overrides, out_dir=args.out,
                                     record=not args.no_record, progress=True)
            print(format_summary(summary))
            if not summary.complete:
                reason = summary.stop_reason or "stopped"
                print(f"coopctl: run stopped early ({reason}); the partial results are in "
                      f"{summary.folder}", file=sys.stderr)
                return 130 if reason.startswith("interrupted") else 3
        # --- end run ---
        # --- validate / sweep (issue 6) ---
        elif args.command == "validate":

            from .validation import validate

            print(validate(args.config, args.out, duration=args.duration,
                           samples=args.samples).summary())
        elif args.command == "sweep":
            from .sweep import sweep

            result = sweep(args.config, args.grid, fixed=args.fixed, workers=args.workers,
                           dask_address=args.dask, out_dir=args.out,
                           record=not args.no_record, progress=True)
            print(result.summary())
            if result.failed:
                return 3
        # --- end validate / sweep ---
    except CoopctlError as exc:
        print(f"coopctl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("coopctl: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
