"""`patrolbot bench`: reproducible benchmarks, one module per benchmark (see docs/benchmarks.md).

Each module exposes `run(quick: bool = False, **options) -> dict` (the `--json` object without
the machine) and `table(result) -> str`. `NAMES` lists them in the order `bench all` runs them.
"""

NAMES = ("codec", "world", "protect", "cycle", "lockstep", "loop", "tracking", "fleet", "foxglove", "ros2")
