"""`sim://[SCENARIO]`: an emulator started in-process on 127.0.0.1, reached over a real TCP socket.

The only driver module that imports `sim_server`, and only when a sim:// robot is opened,
so the driver never depends on the emulator otherwise.
"""

from __future__ import annotations

from typing import Any

from .errors import UnavailableError


class SimLink:
    """Owns an in-process `EmulatorServer` (lockstep allowed) and tells the driver where it listens."""

    def __init__(self, scenario: str = "", *, robot_params: str = "patrolbot",
                 overrides: list[str] | None = None, seed: int = 0, speed: float = 1.0):
        self.scenario_name = scenario or "nominal"
        self._scenario = scenario
        self._robot_params = robot_params
        self._overrides = overrides
        self._seed = seed
        self._speed = speed
        self.server: Any = None

    def start(self) -> str:
        """Start the emulator; return its `tcp://127.0.0.1:PORT`."""
        from sim_server.scenario import load_scenario
        from sim_server.server import EmulatorServer

        from .params import load_robot_params

        params = load_robot_params(self._robot_params)
        scenario = load_scenario(self._scenario or "nominal", self._overrides)
        server = EmulatorServer(params, scenario, host="127.0.0.1", port=0, robots=1,
                                speed=self._speed, allow_lockstep=True, seed=self._seed)
        server.start()
        self.server = server
        for ep in server.endpoints:
            if "tcp" in ep:
                return f"tcp://{ep['tcp']}"
        self.stop()
        raise UnavailableError("in-process emulator started without a TCP endpoint")

    def stop(self) -> None:
        server, self.server = self.server, None
        if server is not None:
            server.stop()
