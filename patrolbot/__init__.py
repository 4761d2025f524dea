"""patrolbot: ARCOS driver, controller and emulator for the MobileRobots PatrolBot."""

__version__ = "0.1.0"
