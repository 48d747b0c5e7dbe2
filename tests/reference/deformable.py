"""Re-export of :mod:`coopctl._reference.deformable` (moved into the package)."""

from coopctl._reference.deformable import (  # noqa: F401
    LWA,
    PLANAR_ROWS,
    DeformableReference,
    ReferenceDynamics,
)
