"""The text of a rerun recording (:mod:`coopctl.app.recording`): what it holds and how.

``/info`` (the run, its completeness, the scene's rate, magnification, force scale,
how the arms are drawn), ``/run/status`` and ``/run/complete``, ``/scene/scales`` and
its scalars, and ``/qp/status_codes`` (:func:`log_info`).
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr

from coopctl.app.recording_object import DEFORMATION_SHARE, MAX_MAGNIFICATION
from coopctl.app.recording_paths import TIMELINE
from coopctl.app.recording_rate import CONTENT_SHARE, CUTOFF_MARGIN, FILTER_ORDER, MIN_SCENE_RATE
from coopctl.app.recording_scene import FORCE_PERCENTILE, FORCE_SHARE, SceneSummary
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem
from coopctl.sim.result import ClosedLoopResult

__all__ = ["log_info", "run_status"]

_STATUS_MEANING = {
    "optimal": "the QP solved with every constraint",
    "square": "articulated object: W_s is square, torques from the inverse dynamics (no QP)",
    "relaxed": "the QP was infeasible; the motion constraint was relaxed into a weighted term",
    "fallback": "the QP failed; the last safe torque was applied",
    "pd": "flexible object: joint PD hold on the feedforward (no elastic LQR)",
    "lqr": "flexible object: joint PD hold plus the elastic LQR",
    "lqg": "flexible object on a cell's sensors: collocated joint loop, observer and LQR",
}


def _markdown(text: str) -> rr.TextDocument:
    return rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN)


def run_status(result: ClosedLoopResult) -> str:
    """Return ``/run/status``: whether the run is complete, and why not."""
    complete = bool(getattr(result, "complete", True))
    sensors = getattr(result, "sensors", "oracle")
    read = ("sensors: cell (encoders and wrist force/torque sensors)" if sensors == "cell"
            else "sensors: oracle (the controller read the plant's own state)")
    if complete:
        return f"complete: true\n\n{read}"
    reason = getattr(result, "stop_reason", None) or "stopped early"
    return (f"complete: false\n\nstop reason: {reason} (the recording holds the ticks so "
            f"far)\n\n{read}")


def _automatic_magnification(scene: SceneSummary) -> str:
    """Return how the automatic magnification was chosen, its ceiling or floor named."""
    if scene.peak <= 0.0:
        return "automatic: no vibration to draw"
    wanted = DEFORMATION_SHARE * scene.size / scene.peak
    share = (f"the largest drawn vibration, {scene.peak:.3g} m, as {DEFORMATION_SHARE:.0%} of "
             f"the object's size, {scene.size:.3g} m")
    if wanted > MAX_MAGNIFICATION:
        return f"automatic, at its x{MAX_MAGNIFICATION:g} ceiling: {share} would need x{wanted:.4g}"
    if wanted < 1.0:
        return f"automatic, at its x1 floor: {share} would shrink it"
    return f"automatic: {share}"


def _scene_lines(scene: SceneSummary, tick_rate: float) -> list[str]:
    """Return the info's lines on the scene: rate and filter, deformation, forces, arms."""
    s = scene.sampling
    if s.chosen == "given":
        how = "given, in whole ticks"
    elif scene.rest == "rigid":
        how = f"automatic: {MIN_SCENE_RATE:g} Hz, a rigid object has no vibration"
    else:
        how = (f"automatic: {4 * CUTOFF_MARGIN:g} x the frequency under which "
               f"{CONTENT_SHARE:.0%} of the vibration's displacement variance lies, at least "
               f"{MIN_SCENE_RATE:g} Hz, at most the loop's rate")
    lines = [f"* scene at {s.rate:.4g} Hz (one frame every {s.stride} ticks of the "
             f"{tick_rate:.4g} Hz loop; {how})"]
    if scene.rest != "rigid":
        lines.append(f"* the drawn deformation is low-pass filtered at {s.cutoff:.4g} Hz (the "
                     f"scene rate / 4; Butterworth, order {FILTER_ORDER}, forward and backward): "
                     f"{s.removed_share:.3g} of the vibration's displacement variance lies "
                     "above the cutoff and is not drawn (the time series keep it)")
        if scene.unfiltered_from is not None:
            lines.append(f"* the ticks from t = {scene.unfiltered_from:.6g} s on (the first "
                         "with a non-finite elastic coordinate) are drawn unfiltered; the "
                         "filter and the scene rate use the finite ticks before it, the "
                         "magnification and the force scale the finite values only")
        chosen = "given" if scene.magnify_given else _automatic_magnification(scene)
        rest = ("the plant's static deflection at the reference pose (`q_e_static`, "
                "re-solved on the ticks the controller re-designs)" if scene.rest == "q_e_static"
                else "the undeformed shape (the result holds no rest shape)")
        lines.append(f"* deformation: the vibration about {rest} magnified "
                     f"x{scene.magnification:.4g} ({chosen}); `/scene/object/rest` is the rest "
                     "shape, unmagnified")
    force = "given" if scene.force_given else (
        f"automatic: the {FORCE_PERCENTILE:g}th percentile of the drawn grasp-force norms, "
        f"{scene.force_reference:.4g} N, drawn as {FORCE_SHARE:.0%} of the object's size")
    lines.append(f"* force arrows: {scene.force_scale:.4g} m/N ({force})")
    lines.append("* reference pose: the faint outline `/scene/reference/ghost` (rest shape, "
                 "unmagnified) and the frame `/scene/reference/frame`")
    lines += [f"* arm `{name}`: {how_drawn}" for name, how_drawn in scene.arms.items()]
    return lines


def _partial(t: Array, partial: bool) -> str:
    """Return the info's note on a partial recording: where its last tick is."""
    if not partial:
        return ""
    end = f"its last tick at t = {t[-1]:.4g} s" if t.size else "no tick"
    return f" (a partial recording: the run stopped early, {end})"


def _info(system: CooperativeSystem, result: ClosedLoopResult, t: Array,
          internal: Sequence[str], scene: SceneSummary, tick_rate: float) -> str:
    span = f"{t[0]:.4g} .. {t[-1]:.4g} s" if t.size else "empty"
    status = run_status(result).split("\n\n")
    lines = [
        f"# coopctl run: `{system.name}`",
        "",
        "**" + status[0] + "**" + _partial(t, len(status) > 2)
        + "".join(f"; {s}" for s in status[1:]),
        "",
        f"* object class: {system.object_class}; task dimension {system.dim}; "
        f"{len(system.arms)} arms; {system.n_elastic} elastic coordinates",
        f"* {t.size} ticks ({span}), timeline `{TIMELINE}` (simulated seconds)",
        f"* internal-wrench directions: {', '.join(internal) or 'none'}",
        *_scene_lines(scene, tick_rate),
        "",
        "Entity paths are documented in `coopctl.app.recording` and docs/run-folder.md "
        "(\"Recording entity paths\").",
    ]
    return "\n".join(lines)


def _scales(scene: SceneSummary) -> str:
    s = scene.sampling
    return (f"# Scene scales\n\n* rate: {s.rate:.4g} Hz; deformation low-pass cutoff "
            f"{s.cutoff:.4g} Hz (`/scene/scales/rate`, `/scene/scales/cutoff`)\n"
            f"* deformation: the vibration about the rest shape drawn x{scene.magnification:.4g} "
            f"(`/scene/object/shape`, `/scene/object/nodes`)\n"
            f"* force: {scene.force_scale:.4g} m/N (`/scene/grasps/*/force`; from "
            f"{scene.force_reference:.4g} N, the {FORCE_PERCENTILE:g}th percentile)\n"
            f"* object size: {scene.size:.4g} m")


def log_info(rec: rr.RecordingStream, system: CooperativeSystem, result: ClosedLoopResult,
             t: Array, internal: Sequence[str], scene: SceneSummary, tick_rate: float,
             status_table: dict[str, int]) -> None:
    """Log every static text and scale of the recording (module docstring)."""
    rows = "\n".join(f"| {c} | `{s}` | {_STATUS_MEANING.get(s, 'reported by the controller')} |"
                     for s, c in sorted(status_table.items(), key=lambda kv: kv[1]))
    rec.log("/qp/status_codes", _markdown(
        "# QP status codes (`/qp/status`)\n\n| code | status | meaning |\n|---|---|---|\n"
        + rows), static=True)
    rec.log("/scene/scales", _markdown(_scales(scene)), static=True)
    for name, value in (("deformation", scene.magnification), ("force", scene.force_scale),
                        ("rate", scene.sampling.rate), ("cutoff", scene.sampling.cutoff)):
        rec.log(f"/scene/scales/{name}", rr.Scalars(value), static=True)
    rec.log("/info", _markdown(_info(system, result, t, internal, scene, tick_rate)),
            static=True)
    rec.log("/run/status", _markdown(run_status(result)), static=True)
    rec.log("/run/complete", rr.Scalars(
        float(bool(getattr(result, "complete", True)))), static=True)
