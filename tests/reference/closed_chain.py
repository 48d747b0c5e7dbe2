"""Re-export of :mod:`coopctl.testing.closed_chain` (moved into the package)."""

from coopctl.testing.closed_chain import (  # noqa: F401
    DIRS,
    TYPES,
    ReferenceChain,
    ReferenceResult,
    khalil_placement,
    mdh_arm_model,
    rpy_rotation,
)
