"""Shared helpers for tests that open real Zenoh sessions on loopback (no multicast, no gossip)."""

from __future__ import annotations

import threading
from typing import Any

import zenoh
from helpers_emu import free_port as free_port  # re-exported: tests import it from here too
from helpers_emu import wait_until as wait_until

from patrolbot.telemetry.zenoh_config import zenoh_config


def loopback_conf(listen: list[str] | None = None, connect: list[str] | None = None,
                  mode: str = "peer", extra: dict[str, Any] | None = None,
                  config_file: str | None = None) -> zenoh.Config:
    """A session config from the bundled default (or `config_file`) with explicit endpoints only."""
    return zenoh_config(config_file, connect=connect or [], listen=listen or [], mode=mode,
                        extra={"scouting/multicast/enabled": False, "scouting/gossip/enabled": False,
                               **(extra or {})})


def endpoint(port: int, proto: str = "tcp") -> str:
    return f"{proto}/127.0.0.1:{port}"


class Collector:
    """A subscriber keeping every sample as (key, encoding, payload bytes)."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.samples: list[tuple[str, str, bytes]] = []
        self._lock = threading.Lock()
        self.sub = session.declare_subscriber(key, self._on)

    def _on(self, s: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append((str(s.key_expr), str(s.encoding), s.payload.to_bytes()))

    def keys(self) -> list[str]:
        with self._lock:
            return [k for k, _, _ in self.samples]

    def __len__(self) -> int:
        with self._lock:
            return len(self.samples)
