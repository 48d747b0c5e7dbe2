"""The recording options of ``coopctl run``: ``--no-record``, ``--scene-rate``, ``--magnify``.

:func:`add_recording_arguments` adds them to the ``run`` sub-command's parser (a value
that is not a finite number above 0 is an argparse error, exit code 2, before
anything runs); :func:`recording_options_of` turns the parsed arguments into the
:class:`~coopctl.app.recording_options.RecordingOptions` the run's recording is
written with (the run adds the config's URDF files, the arms' meshes).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from coopctl.app.recording_options import RecordingOptions, positive_finite
from coopctl.errors import ConfigError

__all__ = ["add_recording_arguments", "recording_options_of"]


def _positive(name: str) -> Callable[[str], float]:
    """Return argparse's ``type`` for option ``name``: a finite number above 0."""

    def parse(text: str) -> float:
        try:
            value = positive_finite(name, float(text))
        except (ValueError, ConfigError) as exc:
            message = exc.args[0] if isinstance(exc, ConfigError) else f"not a number: {text!r}"
            raise argparse.ArgumentTypeError(str(message).removeprefix(f"{name}: ")) from None
        assert value is not None
        return value

    parse.__name__ = name
    return parse


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--no-record``, ``--scene-rate`` and ``--magnify`` to ``run``'s ``parser``."""
    parser.add_argument("--no-record", action="store_true", help="do not write recording.rrd")
    parser.add_argument("--scene-rate", type=_positive("--scene-rate"), default=None,
                        metavar="HZ", help="frames per second of the recording's 3-D scene "
                        "(default: 8 x the frequency under which 99 %% of the vibration "
                        "lies, at least 100 Hz, at most the control rate); the drawn "
                        "deformation is low-pass filtered at a quarter of it")
    parser.add_argument("--magnify", type=_positive("--magnify"), default=None, metavar="X",
                        help="magnification of the vibration about the rest shape in the "
                        "recording's scene (default: automatic, the largest vibration "
                        "drawn as 5 %% of the object's size)")


def recording_options_of(args: argparse.Namespace) -> RecordingOptions:
    """Return the options of parsed ``run`` arguments (``--scene-rate``, ``--magnify``).

    The run adds the config's URDF files (the arms' meshes).
    """
    return RecordingOptions(scene_rate=args.scene_rate, magnify=args.magnify)
