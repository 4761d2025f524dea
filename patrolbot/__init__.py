"""patrolbot: ARCOS driver, controller and emulator for the MobileRobots PatrolBot."""

from ._version import __version__

__all__ = ["__version__"]
