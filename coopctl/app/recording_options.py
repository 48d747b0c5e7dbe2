"""What a caller may choose of a rerun recording (:mod:`coopctl.app.recording`).

:class:`RecordingOptions` holds the scene's rate, the deformation's magnification, the
force arrows' scale and the arms' URDF files (their meshes), each checked when made.
``coopctl run --scene-rate HZ --magnify X`` builds one and passes it to
:func:`~coopctl.app.experiment.run_experiment` (``recording=``), which adds the
config's URDF files (:func:`urdf_files`) and hands it to the run folder's recording.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from types import MappingProxyType

from coopctl.config.schema import SystemConfig
from coopctl.errors import ConfigError

__all__ = ["RecordingOptions", "positive_finite", "urdf_files"]


def positive_finite(name: str, value: float | None) -> float | None:
    """Return ``value`` as a float, None kept; else a :class:`ConfigError` naming ``name``.

    Raises
    ------
    ConfigError
        If ``value`` is not a number, not finite, or not above zero.
    """
    if value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(name, f"must be a number above 0, got {value!r}") from None
    if not math.isfinite(number) or number <= 0.0:
        raise ConfigError(name, f"must be a finite number above 0, got {value!r}; leave it "
                          "out for the automatic choice")
    return number


@dataclass(frozen=True)
class RecordingOptions:
    """The caller's choices for a recording; None is the automatic choice.

    Attributes
    ----------
    scene_rate
        Frames of the 3-D scene per second of simulated time [Hz]; None: eight times
        the frequency under which 99 % of the vibration's displacement variance lies
        (at least 100 Hz, at most the tick rate;
        :func:`coopctl.app.recording_rate.scene_sampling`).
    magnify
        Magnification of the vibration about the rest shape in the scene [-]; None:
        the largest drawn displacement shows as 5 % of the object's size (never
        below 1, at most 1000).
    force_scale
        Arrow length per newton of grasp force [m/N]; None: the 95th percentile of
        the drawn grasp-force norms shows as 25 % of the object's size.
    arm_urdfs
        URDF file of each arm, by arm name: its visual meshes are drawn
        (:mod:`coopctl.app.recording_meshes`); an arm not in it is drawn as lines.

    Raises
    ------
    ConfigError
        If a rate, magnification or scale is not a finite number above 0 (named
        ``--scene-rate``, ``--magnify``, ``force_scale``).
    """

    scene_rate: float | None = None
    magnify: float | None = None
    force_scale: float | None = None
    arm_urdfs: Mapping[str, Path] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check every number (a finite value above 0, or None)."""
        for name, attr in (("--scene-rate", "scene_rate"), ("--magnify", "magnify"),
                           ("force_scale", "force_scale")):
            object.__setattr__(self, attr, positive_finite(name, getattr(self, attr)))
        object.__setattr__(self, "arm_urdfs", MappingProxyType(
            {str(k): Path(v) for k, v in dict(self.arm_urdfs).items()}))


def urdf_files(cfg: SystemConfig, base_dir: Path | str = ".") -> dict[str, Path]:
    """Return the URDF file of each URDF arm of a validated config, by arm name.

    A ``package`` URDF is found in the installed distribution
    (``cmeel.prefix/share/<package>/<path>``, as the arm builder reads it), a plain
    ``path`` from ``base_dir`` (the config file's folder).  Arms whose file is not
    found (or DH arms) are left out: the recording draws them as lines and says so.
    """
    out: dict[str, Path] = {}
    for arm in cfg.arms:
        urdf = arm.urdf
        if urdf is None:
            continue
        if urdf.package is None:
            path = (Path(base_dir) / urdf.path).resolve()
        else:
            try:
                dist = metadata.distribution(urdf.package)
            except metadata.PackageNotFoundError:
                continue
            path = Path(str(dist.locate_file(f"cmeel.prefix/share/{urdf.package}/{urdf.path}")))
        if path.is_file():
            out[arm.name] = path
    return out
