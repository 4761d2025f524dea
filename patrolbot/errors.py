"""The errors every part raises, as types: code branches on the type, never on the message text.

The CLI turns each into one line and an exit code (`patrolbot.cli.exits`); the library itself
knows nothing about exit codes.

    PatrolbotError
    ├── ConfigError          a configuration file or value is invalid
    │   └── PathBlocked      a planned path does not keep the protective clearance from the map
    ├── UsageError           a command-line value or robot string is invalid
    ├── IOFailure            a file could not be read or written
    ├── Cancelled            a run was cancelled on request (cmd/cancel)
    ├── CommandRejected      a service command refused before it reached the robot (kind, reason)
    └── UnavailableError     a robot, device, host or network endpoint could not be reached
        ├── MissingDependency an optional extra is needed but not installed
        └── LinkError        the link to the robot is not usable
            ├── NotConnected no link: never connected, closed, or down (a command is refused, not queued)
            ├── LinkLost     the link was up and went down (reported once)
            └── LinkTimeout  no SIP within the time asked for (also a TimeoutError)
    Terminated (KeyboardInterrupt)  SIGTERM, raised in the main thread so every cleanup path runs

The sans-IO protocol has its own two (`patrolbot.protocol.errors`: bytes that are not ARCOS, and
a session used in the wrong state); it imports nothing, this module included.
"""

from __future__ import annotations


class PatrolbotError(Exception):
    """Base class: a message for the user, on one line."""


class ConfigError(PatrolbotError):
    """A configuration file or value is invalid (names the file, key and what was expected)."""


class PathBlocked(ConfigError):
    """A planned path does not clear the map by the protective clearance (refused before it runs)."""


class UsageError(PatrolbotError):
    """A command-line value is invalid."""


class UnavailableError(PatrolbotError):
    """A robot, device, host or network endpoint could not be reached."""


class IOFailure(PatrolbotError):
    """A file could not be read or written."""


class LinkError(UnavailableError):
    """The link to the robot is not usable (base of the three cases below)."""


class NotConnected(LinkError):
    """There is no link: never connected, closed for good, or down while reconnecting.
    A command raising this was refused, not queued."""


class LinkLost(LinkError):
    """The link was up and went down (EOF, write failure, no SIP for the link timeout)."""


class LinkTimeout(LinkError, TimeoutError):
    """No SIP arrived within the time the caller asked for; the link may still be up."""


class Cancelled(PatrolbotError):
    """A run was cancelled on request (the service's cmd/cancel, cmd/stop, ...)."""


class CommandRejected(PatrolbotError):
    """A service command (`cmd/*`) that must not reach the robot. `kind` is what its reply says:
    "malformed" (not a valid command) or "rejected" (valid, but not allowed now or beyond a limit)."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind
        self.reason = reason


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that every cleanup path runs (like Ctrl-C)."""


class MissingDependency(UnavailableError):
    """An optional package (an extra such as `patrolbot[plots]`) is needed but not installed."""
