"""Re-export of :mod:`coopctl.testing.deformable` (moved into the package)."""

from coopctl.testing.deformable import (  # noqa: F401
    LWA,
    PLANAR_ROWS,
    DeformableReference,
    ReferenceDynamics,
)
