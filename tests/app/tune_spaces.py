"""Small space files for the tune tests (paper_flexible, one or three plants)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "paper_flexible.yaml"


def small_space(tmp: Path, **changes: Any) -> Path:
    """Write a 2-parameter, 1-plant space (0.3 s screen, no confirmation) and return it."""
    space: dict[str, Any] = {
        "parameters": {"controller.lqr.pose_weight": {"low": 1.0, "high": 1.0e4, "log": True},
                       "controller.lqr.elastic_weight": {"low": 100.0, "high": 1.0e4,
                                                         "log": True}},
        "objectives": ["pose_excursion", "decay_time"],
        "constraints": {"torque_ratio": 3.0},
        "variants": [{"name": "nominal"}],
        "screen": {"duration": 0.3},
        "confirm": {"max_trials": 0},
        "sampler": {"name": "nsga2", "seed": 3, "batch": 4},
        "bound": {"decay_times": []},
    }
    space.update(changes)
    path = tmp / "space.yaml"
    path.write_text(yaml.safe_dump(space, sort_keys=False))
    return path
