"""Re-export of :mod:`coopctl._reference.closed_chain` (moved into the package)."""

from coopctl._reference.closed_chain import (  # noqa: F401
    DIRS,
    TYPES,
    ReferenceChain,
    ReferenceResult,
    _khalil,
    _mdh_arm,
    _rpy,
)
