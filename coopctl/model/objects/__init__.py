"""Object models held by the arms: the :class:`ObjectModel` interface and its bodies."""

from coopctl.model.objects.base import ObjectModel
from coopctl.model.objects.rigid import RigidObject

__all__ = ["ObjectModel", "RigidObject"]
