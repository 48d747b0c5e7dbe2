"""coopctl's plant against MuJoCo on a lumped strip, paper_flexible (issue 4).

Run: ``.venv/bin/python benchmarks/bench_mujoco.py`` (repository root; needs the
optional extra ``bench``: ``pip install -e .[bench]`` or ``pip install mujoco``;
without it the script says so and exits 0).  ``--quick`` runs in under 30 s
(fewer repeats, shorter runs, no K convergence and no undamped bisection).

1. Reference frequencies: coopctl's lowest 3 closed-chain frequencies of
   paper_flexible (``system.natural_frequencies``: gravity off, every joint free)
   with a Craig-Bampton basis of 22 coordinates (converged, the reference) and
   with the config's own free-free basis of 22 modes.
2. MuJoCo (benchmarks/mujoco_strip.py): the same arms and the strip as K rigid
   segments with rotational springs, closed at grasp 2 by a connect equality.
   Its frequencies are linearised twice: with the closure hard (eigenproblem of
   finite-difference stiffness and ``mj_fullM`` on the constraint's null space)
   and as stepped (``mjd_transitionFD`` at the stable step, soft closure and the
   integrator included, lambda = log(mu) / h).
3. Largest stable step by bisection (2 s of free motion from a small velocity
   perturbation, gravity off: no NaN, no MuJoCo bad-acceleration warning, energy
   below twice its start) with the default integrator (Euler) and implicitfast.
4. Real-time factor, same run, same process: MuJoCo at that step for 0.5 s, the
   arm-1 motors driven by the bench_plant torque law (``amp sin(6 pi t)`` about
   the holding torque: zero, as MuJoCo's runs are gravity-free from the nominal
   configuration, an equilibrium; the cost of a MuJoCo step does not depend on
   gravity), ``mj_step`` from a Python loop that sets ``ctrl`` every step, and
   ``mujoco.rollout`` (the loop in C, controls precomputed); coopctl's Plant at
   dt = 1 ms through bench_plant's own timing function (from its static
   equilibrium, gravity on).  Medians of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks import mujoco_strip as ms  # noqa: E402

CONFIG = ROOT / "configs" / "paper_flexible.yaml"


def coopctl_system(base: dict, basis: str, count: int):  # noqa: ANN201
    import coopctl

    cfg = copy.deepcopy(base)
    cfg["object"]["modes"] = {"basis": basis, "count": count}
    return coopctl.build_system(coopctl.parse_config(cfg), CONFIG.parent)


def worst(f: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(f[:3] - ref) / ref))


def fmt(f: np.ndarray) -> str:
    return ", ".join(f"{x:.4g}" for x in f[:3])


def mujoco_rtf(model, duration: float, repeats: int) -> tuple[float, float]:  # noqa: ANN001
    """Median RTF of a Python mj_step loop and of mujoco.rollout (gravity off)."""
    import mujoco
    from mujoco import rollout

    ms._gravity_off(model)
    h = model.opt.timestep
    steps = int(round(duration / h))
    amp = np.linspace(1.0, -1.0, model.nu) * 2.0
    times = np.arange(steps) * h
    ctrl = np.sin(6 * np.pi * times)[:, None] * amp[None, :]
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)

    def loop() -> float:
        mujoco.mj_resetData(model, data)
        mujoco.mj_forward(model, data)
        t0 = time.perf_counter()
        for _ in range(steps):
            data.ctrl[:] = amp * np.sin(6 * np.pi * data.time)
            mujoco.mj_step(model, data)
        wall = time.perf_counter() - t0
        if not np.all(np.isfinite(data.qpos)):
            raise RuntimeError("MuJoCo run diverged")
        return duration / wall

    def roll() -> float:
        t0 = time.perf_counter()
        state, _ = rollout.rollout(model, data, state0[None, :], ctrl[None, :, :])
        wall = time.perf_counter() - t0
        if not np.all(np.isfinite(state)):
            raise RuntimeError("MuJoCo rollout diverged")
        return duration / wall

    loop(), roll()  # warm-up
    return (statistics.median(loop() for _ in range(repeats)),
            statistics.median(roll() for _ in range(repeats)))


def main() -> None:
    """Print the tables."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--segments", type=int, default=20, help="K, strip segments")
    parser.add_argument("--duration", type=float, default=0.5, help="timed run [s]")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--stable-duration", type=float, default=2.0,
                        help="free motion of each stability probe [s]")
    parser.add_argument("--quick", action="store_true",
                        help="under 30 s: 1 s probes, 0.2 s runs, 3 repeats, fewer tables")
    args = parser.parse_args()
    try:
        import mujoco
    except ImportError:
        print("bench_mujoco: mujoco is not installed (optional extra 'bench': "
              "pip install mujoco); skipped.")
        return
    from benchmarks.bench_plant import plant_rtf

    if args.quick:
        args.duration, args.repeats, args.stable_duration = 0.2, 3, 1.0
    ms.quiet_warnings()
    base = yaml.safe_load(CONFIG.read_text())
    k = args.segments
    print(f"mujoco {mujoco.__version__}, K = {k} segments, paper_flexible\n")

    # 1. coopctl's frequencies
    cb22, ff22 = coopctl_system(base, "craig_bampton", 22), coopctl_system(base, "free_free", 22)
    f_cb = cb22.natural_frequencies()[:3]
    f_ff = ff22.natural_frequencies()[:3]
    print(f"coopctl Craig-Bampton 22 (reference): {fmt(f_cb)} Hz")
    print(f"coopctl free-free 22:                 {fmt(f_ff)} Hz "
          f"(worst {100 * worst(f_ff, f_cb):.2f} % above)")

    # 2. MuJoCo's frequencies, closure hard, and the convergence in K
    ks = (k,) if args.quick else tuple(sorted({10, k, 2 * k, 4 * k}))
    print("\n| K | MuJoCo f1, f2, f3 [Hz], closure hard | worst error vs CB-22 |")
    print("|---|---|---|")
    for kk in ks:
        f = ms.frequencies_projected(ms.load(base, kk, 1e-4))
        print(f"| {kk} | {fmt(f)} | {100 * worst(f, f_cb):.2f} % |")
    f_hard = ms.frequencies_projected(ms.load(base, k, 1e-4))
    print(f"highest lumped frequency (K = {k}): {f_hard[-1]:.0f} Hz")

    # 3. stable steps
    steps = {}
    print("\n| integrator | damping | largest stable step [s] |")
    print("|---|---|---|")
    cases = [("Euler", True), ("implicitfast", True)]
    if not args.quick:
        cases += [("Euler", False), ("implicitfast", False)]
    for integ, damp in cases:
        h = ms.max_stable_step(
            lambda dt, i=integ, dmp=damp: ms.load(base, k, dt, integrator=i, damping=dmp),
            1e-5, 1e-3, duration=args.stable_duration)
        steps[(integ, damp)] = h
        print(f"| {integ} | {'Rayleigh beta' if damp else 'none'} | {h:.3g} |")

    # 4. real-time factors, same run
    rows = []
    for integ in ("Euler", "implicitfast"):
        h = steps[(integ, True)]
        model = ms.load(base, k, h, integrator=integ)
        f_step = ms.frequencies_transition(model)
        err = f"{100 * worst(f_step, f_cb):.2f} % ({fmt(f_step)} Hz)"
        r_loop, r_roll = mujoco_rtf(ms.load(base, k, h, integrator=integ), args.duration,
                                    args.repeats)
        rows.append((f"MuJoCo {integ}, K = {k}, mj_step Python loop", h, r_loop, err))
        rows.append((f"MuJoCo {integ}, K = {k}, mujoco.rollout", h, r_roll, err))
    dt = 1e-3
    for name, system, f in (("coopctl Plant, free-free 22 (paper_flexible)", ff22, f_ff),
                            ("coopctl Plant, Craig-Bampton 22", cb22, f_cb)):
        r, _ = plant_rtf(system, args.duration, dt, args.repeats)
        # implicit midpoint on an undamped linear mode: phase 2 atan(w h / 2) a step
        w = 2 * np.pi * f
        f_step = 2 * np.arctan(w * dt / 2) / dt / (2 * np.pi)
        rows.append((name, dt, r, f"{100 * worst(f, f_cb):.2f} %; as stepped "
                                  f"{100 * worst(f_step, f_cb):.2f} % ({fmt(f_step)} Hz)"))
    print("\n| model | step [s] | RTF | worst error, 3 lowest frequencies vs CB-22 |")
    print("|---|---|---|---|")
    for name, h, r, err in rows:
        print(f"| {name} | {h:.3g} | {r:.2f} | {err} |")


if __name__ == "__main__":
    main()
