"""How well can ANY torque sequence hold the pose of paper_flexible's excited strip?

A lower bound for issue 5's "pose within 2 mm / 0.01 rad while the vibration
decays", independent of the controller: the 22-mode plant of
configs/paper_flexible.yaml (arm 2 passive) linearised about its static
equilibrium at the hold (:func:`coopctl.control.linearization.linearize`), discretised by zero-order
hold at the control period, starts from the config's initial state (the first
free-free mode excited); a linear program (scipy HiGHS;
:mod:`coopctl.control.pose_bound`) over the torque sequence
u_0..u_{K-1} then minimises the scale ``s`` with
``|x_k| <= 2 mm s, |y_k| <= 2 mm s, |theta_k| <= 0.01 rad s`` at every tick
k = 1..K, under ``|tau_k| <= limit`` per joint (total torque, holding torque
included), and, with ``--energy``, the vibration energy at tick K at most 1 % of its
start (a box on ``[omega (q_e - q_s), qd_e]`` per mode, which is sufficient), and,
with ``--rate R``, every torque increment per tick at most R [N m] (from the
holding torque at tick 0).
``s < 1``: the band can be held on the linear model by full-state, delay-free
control; ``s > 1``: no controller can.  The optima are bang-bang torque sequences
(a bound, not a controller to run).

``--model controller`` asks the same of the controller's own model (its 4
Craig-Bampton coordinates, from the plant's initial state as the controller reads
it, :class:`coopctl.control.modal_projection.ModalProjection`): whether the model a controller
plans on admits the band at all.

Output folder (``--out``, default ``experiments/out/pose_bound/``):
``pose_bound.png`` (the optimal pose against the band and the plant's response to
the holding torque alone), ``results.json``.

Run (repository root): ``.venv/bin/python experiments/pose_bound.py [--quick]``.
Default: K = 400 (0.4 s), limits 200 and 500 N m, with and without the energy
condition (about 30 s); ``--quick``: 200 N m only, K = 60 without the energy
condition and K = 300 with it.  The rate bound adds constraints: with ``--rate 20``
the default run takes a few minutes.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coopctl.app.files import write_json
from coopctl.app.scripts import script_main, script_parser
from coopctl.config.loop_builder import build_closed_loop
from coopctl.config.parsing import load_config
from coopctl.control.modal_projection import ModalProjection
from coopctl.control.pose_bound import PoseBoundModel, default_band, pose_bound_model
from coopctl.control.pose_bound import pose_lower_bound as library_bound

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "paper_flexible.yaml"
DEFAULT_OUT = ROOT / "experiments" / "out" / Path(__file__).stem
BAND = default_band(3)                  # issue 5: 2 mm, 2 mm, 0.01 rad


def linear_model(config: Path = CONFIG, model: str = "plant") -> dict[str, Any]:
    """The ZOH model ``dx_{k+1} = A dx_k + B du_k`` of the config's plant (``model =
    "plant"``) or of its controller's model (``"controller"``) about its static
    equilibrium at the hold (:func:`coopctl.control.pose_bound.pose_bound_model`), with
    the initial deviation ``dx0`` (:mod:`coopctl.control.lqr` coordinates), the holding
    torque ``tau0`` (a,) [N m], the stiffness ``K`` (N, N), as a dict."""
    setup = build_closed_loop(load_config(config), config.parent)
    system, state = setup.plant.system, setup.plant.state
    if model == "controller":
        controller = setup.controller.system
        state = ModalProjection(controller, system)(state, joints=False)
        system = controller
    elif model != "plant":
        raise ValueError(f"model must be 'plant' or 'controller', got {model!r}")
    hold = np.asarray(setup.reference.at(0.0).pose, dtype=float)
    m = pose_bound_model(system, hold, state, setup.period)
    return {"A": m.A, "B": m.B, "dx0": m.dx0, "tau0": m.tau0,
            "K": m.stiffness, "period": m.period, "d": m.dim, "n": m.n_elastic}


def _bound_model(model: dict[str, Any]) -> PoseBoundModel:
    return PoseBoundModel(model["A"], model["B"], model["dx0"], model["tau0"], model["K"],
                          model["period"], model["d"], model["n"])


def _free_pose(model: dict[str, Any], horizon: int) -> np.ndarray:
    """The pose deviation (K+1, d) [m, rad] under the holding torque alone."""
    free = np.zeros((horizon + 1, model["d"]))
    x = model["dx0"].copy()
    for k in range(horizon + 1):
        free[k] = x[:model["d"]]
        x = model["A"] @ x
    return free


def pose_lower_bound(model: dict[str, Any], horizon: int, limit: float,
                     energy: bool, rate: float | None = None) -> dict[str, Any]:
    """The LP of the module docstring (:func:`coopctl.control.pose_bound.pose_lower_bound`,
    band :data:`BAND`) as a dict: the scale ``s``, the optimal pose (K, d) [m, rad] and
    torques (K, a) [N m], re-simulated on the model.  ``rate`` [N m]: the bound on each
    torque increment per tick (None: none)."""
    r = library_bound(_bound_model(model), horizon, limit, energy, rate, BAND[:model["d"]])
    out: dict[str, Any] = {"horizon": horizon, "limit": limit, "energy_condition": energy,
                           "rate": rate, "solve_time": r.solve_time, "status": r.status,
                           "scale": r.scale}
    if r.scale is not None:
        out.update(pose=r.pose, tau=r.tau, peak=r.peak, free_peak=r.free_peak,
                   energy_final_ratio=r.energy_final_ratio)
    return out


def _plot(model: dict[str, Any], results: list[dict[str, Any]], path: Path,
          title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    horizon = max(r["horizon"] for r in results)
    free = _free_pose(model, horizon)
    t = np.arange(1, horizon + 1) * model["period"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5))
    for i, (ax, name, unit, k) in enumerate(zip(
            axes, ("x", "y", "theta"), ("mm", "mm", "mrad"), (1e3, 1e3, 1e3), strict=True)):
        ax.plot(t, free[1:, i] * k, color="0.6", label="holding torque alone")
        for r in results:
            if r.get("scale") is None:
                continue
            tag = f"|tau| <= {r['limit']:g} N m" + (", E_K <= 1 %" if r["energy_condition"]
                                                    else "")
            ax.plot(t[:r["horizon"]], r["pose"][:, i] * k, label=f"{tag}: s = {r['scale']:.3f}")
        ax.axhline(BAND[i] * k, color="k", ls="--", lw=0.8)
        ax.axhline(-BAND[i] * k, color="k", ls="--", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} error [{unit}]")
        lim = 3 * BAND[i] * k
        ax.set_ylim(-lim, lim)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Best pose over all torque sequences (linearised {title}), band dashed")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; returns the exit code."""
    parser = script_parser(__doc__, DEFAULT_OUT, "200 N m only, shorter horizons")
    parser.add_argument("--model", choices=("plant", "controller"), default="plant",
                        help="the plant's 22 modes (default) or the controller's model")
    parser.add_argument("--rate", type=float, default=None,
                        help="bound on each torque increment per tick [N m]")
    args = parser.parse_args(argv)
    if args.rate is not None and not args.rate > 0:
        print(f"--rate must be positive, got {args.rate}", file=sys.stderr)
        return 2
    if args.out.exists() and any(args.out.iterdir()):
        print(f"{args.out} exists and is not empty; give another --out", file=sys.stderr)
        return 2
    model = linear_model(model=args.model)
    cases = [(60, 200.0, False), (300, 200.0, True)] if args.quick else \
        [(400, lim, en) for lim in (200.0, 500.0) for en in (False, True)]
    results = []
    for horizon, limit, energy in cases:
        r = pose_lower_bound(model, horizon, limit, energy, args.rate)
        results.append(r)
        if r["scale"] is None:
            print(f"{args.model}, K = {horizon}, |tau| <= {limit:g} N m, rate {args.rate}, "
                  f"energy condition {energy}: {r['status']}")
            continue
        print(f"{args.model}, K = {horizon}, |tau| <= {limit:g} N m, rate {args.rate}, "
              f"energy condition {energy}: "
              f"s = {r['scale']:.4f}; peak {r['peak'][0] * 1e3:.3f} mm, "
              f"{r['peak'][1] * 1e3:.3f} mm, {r['peak'][2] * 1e3:.3f} mrad "
              f"(holding torque alone: {r['free_peak'][1] * 1e3:.2f} mm in y); "
              f"E_K / E_0 = {r['energy_final_ratio']:.4f}; LP {r['solve_time']:.1f} s")
    args.out.mkdir(parents=True, exist_ok=True)
    _plot(model, results, args.out / "pose_bound.png",
          f"{args.model}, {model['n']} elastic coordinates")
    summary = [{k: v for k, v in r.items() if k not in ("pose", "tau")} for r in results]
    write_json(args.out / "results.json",
               {"config": str(CONFIG.relative_to(ROOT)), "model": args.model,
                "band": BAND, "cases": summary})
    print(f"written to {args.out}")
    return 0


if __name__ == "__main__":
    script_main(main, __file__)
