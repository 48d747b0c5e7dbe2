"""The arms' URDF meshes in a rerun recording's scene (:mod:`coopctl.app.recording`).

:func:`urdf_meshes` reads a URDF's ``<link>`` elements (no mesh is loaded: the file
names and their placements only) and keeps, for each link, the meshes rerun draws
itself (:data:`MESH_FORMATS`): the link's visual meshes when rerun reads their
format, else its collision meshes (the UR5 of example-robot-data: visual ``.dae``,
which rerun does not read, collision ``.stl``).  :func:`log_arm_meshes` logs each as
a static :class:`rerun.Asset3D` under ``/scene/arms/<arm>/meshes/<link>_<k>`` with
its world placement at every scene frame (Pinocchio forward kinematics of the arm's
own model, whose root frames carry the arm's base placement).
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from coopctl.app.recording_paths import entity_part
from coopctl.model.arms import Arm
from coopctl.model.spatial import Array, rpy_matrix

__all__ = ["MESH_FORMATS", "ArmMeshes", "LinkMesh", "link_names", "log_arm_meshes", "urdf_meshes"]

MESH_FORMATS = (".stl", ".obj", ".glb", ".gltf")
"""Mesh file suffixes rerun's :class:`~rerun.Asset3D` reads."""


@dataclass(frozen=True)
class LinkMesh:
    """One mesh of a URDF link.

    Attributes
    ----------
    link
        The URDF link's name (a frame of the arm's Pinocchio model).
    path
        The mesh file.
    origin
        Placement of the mesh in the link frame, (4, 4) homogeneous, with the mesh's
        ``scale`` folded into its 3 x 3 block [m].
    kind
        ``"visual"`` or ``"collision"``: which URDF element it came from.
    """

    link: str
    path: Path
    origin: Array
    kind: str


@dataclass(frozen=True)
class ArmMeshes:
    """The meshes of one URDF and what could not be drawn.

    ``meshes`` in link order; ``note`` one line for the recording's info: which kind
    was drawn, how many links, and why any were left out.
    """

    meshes: tuple[LinkMesh, ...]
    note: str


def _origin(element: ET.Element | None, scale: Array) -> Array:
    """Return the (4, 4) placement of a URDF ``<origin>`` with ``scale`` (3,) folded in."""
    xyz = np.zeros(3)
    rpy = np.zeros(3)
    if element is not None:
        xyz = np.array([float(v) for v in element.get("xyz", "0 0 0").split()])
        rpy = np.array([float(v) for v in element.get("rpy", "0 0 0").split()])
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(rpy) * scale[None, :]
    out[:3, 3] = xyz
    return out


def _resolve(filename: str, urdf: Path) -> Path | None:
    """Return the file a URDF mesh name points to, or None if it is not found.

    ``package://<pkg>/<rest>``: ``<pkg>/<rest>`` under the nearest folder above the
    URDF that holds ``<pkg>``; ``file://`` and plain names: absolute, or from the
    URDF's folder.
    """
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://"):].partition("/")
        for folder in urdf.resolve().parents:
            candidate = folder / pkg / rest
            if (folder / pkg).is_dir():
                return candidate if candidate.is_file() else None
        return None
    name = filename.removeprefix("file://")
    path = Path(name) if Path(name).is_absolute() else urdf.parent / name
    return path if path.is_file() else None


def _link_meshes(link: ET.Element, kind: str, urdf: Path) -> tuple[list[LinkMesh], list[str]]:
    """Return a link's ``kind`` meshes rerun reads, and the suffixes of those it does not."""
    found: list[LinkMesh] = []
    unread: list[str] = []
    for element in link.findall(kind):
        mesh = element.find("geometry/mesh")
        if mesh is None:
            continue
        path = _resolve(mesh.get("filename", ""), urdf)
        suffix = Path(mesh.get("filename", "")).suffix.lower()
        if path is None or suffix not in MESH_FORMATS:
            unread.append(suffix if path is not None else "missing")
            continue
        scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
        found.append(LinkMesh(link=link.get("name", ""), path=path,
                              origin=_origin(element.find("origin"), scale), kind=kind))
    return found, unread


@functools.lru_cache(maxsize=16)
def urdf_meshes(urdf: Path) -> ArmMeshes:
    """Return the drawable meshes of every link of a URDF file.

    Per link its visual meshes if rerun reads each of them, else its collision
    meshes; a link with neither (or only formats rerun does not read) is left out and
    named in the note.  An unreadable file gives no mesh and says why.
    """
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        return ArmMeshes((), f"URDF {urdf.name} not read ({exc}): drawn as lines")
    meshes: list[LinkMesh] = []
    kinds: set[str] = set()
    unread: set[str] = set()
    for link in root.findall("link"):
        visual, bad_visual = _link_meshes(link, "visual", urdf)
        chosen = visual
        if bad_visual or not visual:
            collision, _ = _link_meshes(link, "collision", urdf)
            chosen = collision or visual
            unread |= set(bad_visual)
        meshes += chosen
        kinds |= {m.kind for m in chosen}
    if not meshes:
        return ArmMeshes((), f"URDF {urdf.name} has no mesh rerun reads "
                         f"({', '.join(sorted(unread)) or 'none'}): drawn as lines")
    links = len({m.link for m in meshes})
    note = f"{links} links drawn with their URDF {' and '.join(sorted(kinds))} meshes"
    if unread and "collision" in kinds:
        note += (f" (the visual meshes are {', '.join(sorted(unread))}, a format rerun does "
                 "not read)")
    return ArmMeshes(tuple(meshes), note)


def log_arm_meshes(rec: rr.RecordingStream, arm: Arm, meshes: ArmMeshes,
                   link_frames: Sequence[dict[str, Array]], times: list[rr.TimeColumn]) -> int:
    """Log an arm's meshes and their world placements; return how many were logged.

    ``link_frames`` holds, at each scene frame, the world placement (4, 4) [m] of every
    link frame of the arm's model (by link name); a mesh whose link is not a frame of
    the model is skipped.
    """
    base = f"/scene/arms/{entity_part(arm.name)}/meshes"
    logged = 0
    for k, mesh in enumerate(meshes.meshes):
        if not link_frames or mesh.link not in link_frames[0]:
            continue
        placements = np.array([f[mesh.link] @ mesh.origin for f in link_frames])
        path = f"{base}/{entity_part(mesh.link)}_{k}"
        rec.log(path, rr.Asset3D(path=mesh.path), static=True)
        rec.send_columns(path, indexes=times, columns=rr.Transform3D.columns(
            translation=placements[:, :3, 3], mat3x3=placements[:, :3, :3]))
        logged += 1
    return logged


def link_names(meshes: ArmMeshes) -> tuple[str, ...]:
    """Return the links the meshes hang on, each once, in order."""
    return tuple(dict.fromkeys(m.link for m in meshes.meshes))
