"""Object models held by the arms: the :class:`ObjectModel` interface and its bodies."""

from .base import ObjectModel
from .rigid import RigidObject

__all__ = ["ObjectModel", "RigidObject"]
