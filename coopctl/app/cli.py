"""The ``coopctl`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from coopctl.app.cli_recording import add_recording_arguments, recording_options_of
from coopctl.app.cli_sweep import add_sweep_parser, run_sweep
from coopctl.app.cli_tune import add_tune_parser, run_tune
from coopctl.config.schema import SystemConfig
from coopctl.config.system_builder import build_system
from coopctl.errors import CoopctlError
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem

if TYPE_CHECKING:
    from coopctl.app.experiment import RunSummary
    from coopctl.config.loop_builder import ClosedLoopSetup

_CLASS_TEXT = {
    "rigid": "redundant actuation (a > d + N): torques split into object motion and "
    "internal wrenches in null(W_s)",
    "articulated": "W_s square and full rank (a = d + N): rigid and elastic accelerations "
    "are both imposed",
    "flexible": "fewer actuators than coordinates (a < d + N): two-step solution, "
    "the elastic part can only be damped",
}


def describe(system: CooperativeSystem, cfg: SystemConfig | None = None) -> str:
    """Return a human-readable summary of the system at its nominal configuration.

    With its ``cfg`` (file paths absolute), a flexible object's summary adds the
    model's range at rest and at the plant's initial state (:mod:`coopctl.model.model_range`)
    and the basis's convergence check (:func:`basis_convergence`).
    """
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
    if cfg is not None and system.n_elastic:
        lines += _range_lines(system, cfg)
        lines += basis_convergence_lines(cfg)
    return "\n".join(lines)


def _range_lines(system: CooperativeSystem, cfg: SystemConfig) -> list[str]:
    """Return the lines of the model's range at rest and at the plant's initial state.

    The model's range (:mod:`coopctl.model.model_range`) at the static equilibrium at
    the nominal pose and at the plant's initial state.
    """
    from coopctl.config.plant_builder import initial_state
    from coopctl.model.equilibrium import static_equilibrium
    from coopctl.model.model_range import model_range

    out = []
    for label, get in (("at rest", lambda: static_equilibrium(system, system.nominal_pose)[1]),
                       ("initial", lambda: initial_state(system, cfg.plant.initial))):
        try:
            state = get()
        except CoopctlError as exc:
            out.append(f"range       {label}: not evaluated ({exc})")
            continue
        rng = model_range(system, state.q_e, label)
        out.append(f"range       {label:<8} {rng.text()}")
        out += [f"            WARNING: {w}" for w in rng.warnings]
    return out


CONVERGENCE_TOLERANCE = 1e-3
"""A basis is converged when the first five closed-chain frequencies move less than
this (relative) when its coordinate count doubles."""


def basis_convergence(cfg: SystemConfig, count: int = 5, doubled_count: int | None = None
                      ) -> tuple[int, Array, Array] | None:
    """Compute the closed-chain frequencies of the config's object basis at N and 2N.

    The closed-chain frequencies (joints free,
    :meth:`CooperativeSystem.natural_frequencies`) of the config's object basis at N
    and at 2N coordinates.

    Returns ``(N, f_N, f_2N)`` with the lowest ``count`` frequencies [Hz] each, or None
    for an object without a modal basis of its own (rigid, articulated) or where 2N
    exceeds what the mesh offers.  ``doubled_count`` replaces 2N (e.g. every mode of
    the mesh: the full FE chain).
    """
    from coopctl.config.schema import ArticulatedObjectConfig, BeamObjectConfig, FEFileObjectConfig

    oc = cfg.object
    if not isinstance(oc, BeamObjectConfig | FEFileObjectConfig) or \
            isinstance(oc, ArticulatedObjectConfig) or oc.modes.count is None:
        return None
    n = oc.modes.count
    data = cfg.model_dump(mode="json")
    data["object"]["modes"]["count"] = 2 * n if doubled_count is None else doubled_count
    try:
        doubled = build_system(SystemConfig.model_validate(data))
    except CoopctlError:
        return None
    f_n = build_system(cfg).natural_frequencies()[:count]
    return n, f_n, doubled.natural_frequencies()[:count]


def basis_convergence_lines(cfg: SystemConfig) -> list[str]:
    """:func:`basis_convergence` as describe's lines."""
    conv = basis_convergence(cfg)
    if conv is None:
        return []
    n, f_n, f_2n = conv
    change = float(np.max(np.abs(f_2n / f_n - 1.0)))
    verdict = "converged" if change < CONVERGENCE_TOLERANCE else "NOT converged"
    basis = cfg.object.modes.basis  # type: ignore[union-attr]
    lines = [f"basis       {basis}, N = {n}: first {f_n.size} closed-chain frequencies "
             + ", ".join(f"{f:.6g}" for f in f_n) + " Hz",
             f"            at 2N = {2 * n}: " + ", ".join(f"{f:.6g}" for f in f_2n)
             + f" Hz; max relative change {change:.3g} (against {CONVERGENCE_TOLERANCE:g}: "
             f"{verdict})"]
    if change >= CONVERGENCE_TOLERANCE:
        obj = build_system(cfg).obj
        fe = getattr(obj, "fe", None)
        every = None if fe is None else fe.n_dof - (3 if cfg.task == "planar" else 6)
        full = None if every is None else basis_convergence(cfg, doubled_count=every)
        if full is not None:
            excess = (full[1] / full[2] - 1.0) * 100
            lines.append(f"            full FE chain ({every} modes): "
                         + ", ".join(f"{f:.6g}" for f in full[2])
                         + " Hz; this basis is " + ", ".join(f"{x:+.2g}" for x in excess)
                         + " % off")
    return lines


def _slowest(poles: NDArray[np.complex128], period: float, count: int = 3) -> str:
    """Describe the ``count`` slowest-decaying (or fastest-growing) of discrete ``poles``.

    Their time constant [s] and their frequency as sampled at the control rate [Hz]
    (a mode above half the rate shows at its alias).
    """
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
    """Describe the config's closed loop linearised about its hold.

    The linearised loop (:mod:`coopctl.sim.linear_loop`): stability with every plant
    mode, the slowest poles, and the response from the plant's initial state over
    ``run.duration``; or why it does not apply.  File paths in ``cfg`` must be
    absolute (:func:`coopctl.app.overrides.resolve_config`).
    """
    from coopctl.config.loop_builder import build_closed_loop, linearize_loop
    from coopctl.control.flexible_controller import FlexibleController
    from coopctl.sim.linear_loop import close_linear_loop
    from coopctl.sim.metrics import settling_time

    setup = build_closed_loop(cfg)
    if setup.plant.sensors.kind == "cell":
        return _describe_sensed_loop(setup)
    try:
        model = linearize_loop(setup)
    except CoopctlError as exc:
        return f"closed loop not linearised: {exc}"
    loop = setup.controller
    assert isinstance(loop, FlexibleController)
    d, h = model.dim, model.period
    lines = [f"closed loop linearised about the hold: plant {model.stiffness.shape[0]} modes, "
             f"controller {model.inner.n_elastic} coordinates, period {h * 1e3:g} ms"]
    units = ("mm", "mm", "mrad") if d == 3 else ("mm",) * 3 + ("mrad",) * 3
    for name, settings in (("with the LQR", loop.lqr), ("joint PD alone", None)):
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


def _describe_sensed_loop(setup: ClosedLoopSetup) -> str:
    """Describe the loop on a cell's sensors (:mod:`coopctl.sim.sensed_linear_loop`).

    Its stability on the exact zero-order-hold plant and on the simulator's midpoint
    step, and the response over ``run.duration`` from the plant's initial state with
    the observer's estimate started at zero on its steady gain.
    """
    from coopctl.config.loop_builder import linearize_sensed_loop
    from coopctl.sim.metrics import settling_time

    h = setup.period
    lines: list[str] = []
    for step in ("exact", "midpoint"):
        try:
            closed = linearize_sensed_loop(setup, step)
        except CoopctlError as exc:
            return f"closed loop not linearised: {exc}"
        poles = closed.poles
        rho = float(np.abs(poles).max())
        if not lines:
            lines.append(f"closed loop on the cell's sensors linearised about the hold: plant "
                         f"{closed.plant.stiffness.shape[0]} modes, controller "
                         f"{setup.controller.system.n_elastic} coordinates, period "
                         f"{h * 1e3:g} ms, readings {closed.plant.delay} tick(s) late")
        head = f"  {step + ' plant step':<19}  spectral radius {rho:.6f}: "
        if rho >= 1.0:
            lines.append(head + "unstable; " + _slowest(poles, h, 1))
            continue
        lines.append(head + f"stable, slowest time constant {-h / np.log(rho):.3g} s")
        if step == "exact":
            res = closed.response(int(round(setup.duration / h)))
            settle = settling_time(res.t, res.elastic_energy, 0.01)
            lines.append(f"  {'':<19}  from the plant's initial state (estimate zero, steady "
                         f"gain) over {setup.duration:g} s: vibration energy "
                         + _settle_text(res.elastic_energy[0], settle))
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    """Build the command line's parser.

    One sub-command each for describe, run, validate, sweep and tune.
    """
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
    add_recording_arguments(p_run)  # --no-record, --scene-rate, --magnify
    # --- end run ---
    # --- validate / sweep (issue 6) ---
    p_val = sub.add_parser("validate", help="compare the model with an independent reference "
                           "along a simulated motion (the paper's Figs. 4-9)")
    p_val.add_argument("config", help="path to a YAML config")
    p_val.add_argument("--out", default=None,
                       help="output folder (default validation/<config name>-<YYYYmmdd-HHMMSS>)")
    p_val.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    p_val.add_argument("--samples", type=int, default=None,
                       help="compared states (default one every 10 ms)")
    add_sweep_parser(sub)
    # --- end validate / sweep ---
    add_tune_parser(sub)
    return parser


def _incomplete_run(summary: RunSummary) -> int:
    """Say on stderr why a run folder is incomplete and return the exit code.

    The exit code: 130 Ctrl-C, 143 SIGTERM, 3 a run that diverged or failed, or a
    file that could not be written.
    """
    reason = summary.stop_reason or "stopped"
    if summary.missing_files:
        listed = "" if "metrics.json" in summary.missing_files else \
            " (metrics.json lists them as missing_files)"
        print(f"coopctl: error: could not write {', '.join(summary.missing_files)}{listed}; "
              f"the rest of the run is in {summary.folder}", file=sys.stderr)
    if not reason.startswith("write failed"):
        print(f"coopctl: run stopped early ({reason}); the partial results are in "
              f"{summary.folder}", file=sys.stderr)
    if reason.startswith("interrupted: SIGTERM"):
        return 143
    return 130 if reason.startswith("interrupted") else 3


def _validate(args: argparse.Namespace) -> int:
    """Run ``coopctl validate`` and print its summary; return 0."""
    from coopctl.app.validation import validate

    print(validate(args.config, args.out, duration=args.duration,
                   samples=args.samples).summary())
    return 0


#: Sub-commands handled by one function of the parsed arguments (returns the exit code).
_HANDLERS: dict[str, Callable[[argparse.Namespace], int]] = {
    "validate": _validate, "sweep": run_sweep, "tune": run_tune}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``coopctl`` command."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "describe":
            from coopctl.app.overrides import resolve_config

            cfg = resolve_config(args.config, args.overrides)
            print(describe(build_system(cfg), cfg))
            if args.loop:
                print(describe_loop(cfg))
        # --- run (issue 6) ---
        elif args.command == "run":
            from coopctl.app.experiment import format_summary, run_experiment

            summary = run_experiment(args.config, args.overrides, out_dir=args.out,
                                     record=not args.no_record, progress=True,
                                     recording=recording_options_of(args))
            print(format_summary(summary))
            if not summary.complete:
                return _incomplete_run(summary)
        # --- end run ---
        # --- validate / sweep (issue 6) ---
        elif args.command in _HANDLERS:
            return _HANDLERS[args.command](args)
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
