"""Re-export of :mod:`coopctl._reference.bodies` (in the package, like the others)."""

from coopctl._reference.bodies import (  # noqa: F401
    PLANAR_ROWS,
    ArticulatedBodies,
    BodyDynamics,
)
