"""The layout a rerun recording opens with (:mod:`coopctl.app.recording`): its blueprint.

Left, the 3-D scene over the info texts; right, side by side with it, the time
series: pose error (position and rotation), internal wrench against its demand (rigid
class), the vibration energy as ``log10`` with its 1 % line and the most energetic
modes (rerun-sdk 0.41's plots have no log axis, hence ``log10(E / 1 J)``, named so),
and the torques with their limits, one tab per arm (:func:`recording_blueprint`).
The time panel is open on the simulated-time timeline, the blueprint and selection
panels folded.  Sent into the recording with
:meth:`rerun.RecordingStream.send_blueprint`, it is stored in the ``.rrd`` as its own
blueprint store, which the viewer opens with.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

from coopctl.app.recording_paths import TIMELINE
from coopctl.app.recording_series import actuated_joints, pose_error_names
from coopctl.model.system import CooperativeSystem

__all__ = ["VIEW_NAMES", "recording_blueprint"]

VIEW_NAMES = {
    "scene": "Scene (world frame, m)",
    "position": "Pose error: position [m]",
    "rotation": "Pose error: rotation [rad]",
    "internal": "Internal wrench: actual and demand [N, N m]",
    "energy": "Vibration energy: log10(E / 1 J)",
    "torque": "Torques {arm} [N m]{limits}",
}
"""Display name of each view (``{arm}``: the arm's name; ``{limits}``: " and limits" when
the recording holds torque limits)."""


def _pose_views(dim: int) -> list[rrb.TimeSeriesView]:
    names = pose_error_names(dim)
    split = 2 if dim == 3 else 3
    return [rrb.TimeSeriesView(origin="/pose_error", name=VIEW_NAMES[kind],
                               contents=[f"/pose_error/{n}" for n in part])
            for kind, part in (("position", names[:split]), ("rotation", names[split:]))]


def recording_blueprint(system: CooperativeSystem, internal: Sequence[str],
                        limits: bool = False) -> rrb.Blueprint:
    """Return the blueprint of a recording of ``system``.

    ``internal`` are the internal-wrench path parts logged (none: no internal view);
    a system without elastic coordinates has no energy view; arms without actuated
    joints no torque tab; ``limits`` says the torque views hold limits.
    """
    series: list[rrb.Container | rrb.View] = list(_pose_views(system.dim))
    if internal:
        series.append(rrb.TimeSeriesView(origin="/internal", name=VIEW_NAMES["internal"]))
    if system.n_elastic:
        series.append(rrb.TimeSeriesView(origin="/modes/log10_energy",
                                         name=VIEW_NAMES["energy"]))
    arms = list(dict.fromkeys(arm for arm, _ in actuated_joints(system)))
    torques = [rrb.TimeSeriesView(origin=f"/torque/{arm}",
                                  name=VIEW_NAMES["torque"].format(
                                      arm=arm, limits=" and limits" if limits else ""))
               for arm in arms]
    if len(torques) == 1:
        series.append(torques[0])
    elif torques:
        series.append(rrb.Tabs(*torques))
    texts = rrb.Tabs(rrb.TextDocumentView(origin="/info", name="Info"),
                     rrb.TextDocumentView(origin="/scene/scales", name="Scene scales"),
                     rrb.TextLogView(origin="/qp/events", name="QP events"),
                     rrb.TextDocumentView(origin="/qp/status_codes", name="QP status codes"))
    left = rrb.Vertical(rrb.Spatial3DView(origin="/scene", name=VIEW_NAMES["scene"]), texts,
                        row_shares=[3, 1])
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Vertical(*series), column_shares=[3, 2]),
                         rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="expanded", timeline=TIMELINE))

