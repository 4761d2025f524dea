"""Errors that the CLI turns into one clear line and a documented exit code."""

from __future__ import annotations

# Exit codes (sysexits-style), listed in `patrolbot --help` and the README.
EXIT_OK = 0
EXIT_FAILURE = 1  # unexpected error, or a run that aborted
EXIT_USAGE = 2  # bad command-line value (argparse's own code)
EXIT_UNAVAILABLE = 69  # robot, serial device, host or Zenoh endpoint not reachable; optional package missing
EXIT_IOERR = 74  # file could not be read or written
EXIT_CONFIG = 78  # invalid configuration file or value
EXIT_INTERRUPTED = 130  # SIGINT


class PatrolbotError(Exception):
    """Base class: a message for the user and the exit code that goes with it."""

    exit_code = EXIT_FAILURE


class ConfigError(PatrolbotError):
    """A configuration file or value is invalid (names the file, key and what was expected)."""

    exit_code = EXIT_CONFIG


class UsageError(PatrolbotError):
    """A command-line value is invalid."""

    exit_code = EXIT_USAGE


class UnavailableError(PatrolbotError):
    """A robot, device, host or network endpoint could not be reached."""

    exit_code = EXIT_UNAVAILABLE


class LinkError(UnavailableError):
    """The link to the robot is down (a command was refused, not queued)."""


class IOFailure(PatrolbotError):
    """A file could not be read or written."""

    exit_code = EXIT_IOERR


class MissingDependency(UnavailableError):
    """An optional package (an extra such as `patrolbot[plots]`) is needed but not installed."""
