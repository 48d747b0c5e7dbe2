"""Re-export of :mod:`coopctl.testing.bodies` (in the package, like the others)."""

from coopctl.testing.bodies import (  # noqa: F401
    PLANAR_ROWS,
    ArticulatedBodies,
    BodyDynamics,
)
