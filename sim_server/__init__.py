"""The ARCOS firmware emulator (its command is `patrolbot sim`). Importing the package loads nothing
else: the CLI reads the constant below when it builds its help."""

# Robots one Python process carries well: each robot's threads share its interpreter lock, and past
# this many they spend much of their CPU handing it round (`patrolbot sim --processes auto` and the
# fleet benchmark's controller processes both split a fleet by it; docs/benchmarks.md)
ROBOTS_PER_PROCESS = 24
