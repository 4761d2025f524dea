"""`patrolbot` command line: wiring only (parse, load config, start things).

Each subcommand lives in its own module `patrolbot.cli.<name>` exposing
`register(subparsers)`; the parser it adds sets `func=run(args) -> int`. `SUBCOMMANDS` lists
them: a module that is missing or fails to import is an ImportError, never a command that
silently disappears.
"""

from __future__ import annotations

import argparse
import atexit
import difflib
import logging
import os
import re
import signal
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from .._version import __version__
from ..errors import PatrolbotError, Terminated
from ..interrupts import raise_or_defer
from ..paths import use_configs_dir
from .bench import register as _bench
from .cmd import register as _cmd
from .configs import register as _configs
from .dashboard import register as _dashboard
from .demo import register as _demo
from .drive import register as _drive
from .exits import EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, exit_code
from .foxglove_layout import register as _foxglove_layout
from .info import register as _info
from .log import register as _log
from .replay import register as _replay
from .report import register as _report
from .run import register as _run
from .serve import register as _serve
from .sim import register as _sim
from .sweep import register as _sweep
from .teleop import register as _teleop

Register = Callable[[argparse._SubParsersAction], None]

# (command, its module's register(subparsers)) in the order `patrolbot --help` lists them. Imported
# by name, so a missing module says `No module named 'patrolbot.cli.NAME'`.
SUBCOMMANDS: tuple[tuple[str, Register], ...] = (
    ("sim", _sim),
    ("info", _info),
    ("drive", _drive),
    ("run", _run),
    ("demo", _demo),
    ("serve", _serve),
    ("cmd", _cmd),
    ("replay", _replay),
    ("report", _report),
    ("dashboard", _dashboard),
    ("teleop", _teleop),
    ("foxglove-layout", _foxglove_layout),
    ("log", _log),
    ("bench", _bench),
    ("sweep", _sweep),
    ("configs", _configs),
)

# The commands that move a robot (or run one, or ask a service to). A shell starts a script's
# background job (`patrolbot run ... &`) with SIGINT ignored; these take SIGINT back, so that
# `kill -INT` stops the robot as Ctrl-C does in the foreground. The others keep an ignored SIGINT.
MOVES_ROBOT = frozenset({"sim", "drive", "run", "demo", "serve", "cmd", "teleop", "bench", "sweep"})

EPILOG = """where to start:
  patrolbot demo                 the paper's experiment on the bundled emulator: nothing to set up
  patrolbot run sim:// --trajectory fig5    one tracking run, Table II printed
  patrolbot serve sim://         a robot on Zenoh; then `patrolbot dashboard` in another terminal
  patrolbot COMMAND --help       each command's options and examples; README.md, "Everyday use"

exit codes:
  0   success (serve and sim: also when stopped by SIGINT/SIGTERM, their normal end)
  1   unexpected error, a run that aborted or was not confirmed, a command refused (cmd)
  2   bad command-line usage, also a value in the wrong unit
  3   log recover: recovered, but some data was lost
  69  robot, serial device, host or Zenoh endpoint unavailable (also: in use by another client)
  74  a data file (log, log folder) could not be read or written
  78  invalid or missing configuration file (trajectory, gains, scenario, serve config, zenoh)
  130 interrupted (SIGINT); 143 terminated (SIGTERM)
units: data (Zenoh, logs, --json, config files) is SI; command-line speeds are mm/s and deg/s
(README, "Units")
"""


LOG_LEVELS = ["DEBUG", "INFO", "WARNING", "ERROR"]
LOG_LEVEL_HELP = "logging level on stderr (default WARNING); before or after the command"
CONFIGS_HELP = ("a folder of your own configuration files (robots/, controllers/, trajectories/, sim/, "
                "zenoh/), searched first; a name it lacks comes from $PATROLBOT_CONFIGS, /etc/patrolbot, "
                "then the bundled files")


def _on_sigterm(signum, frame):  # noqa: ARG001
    raise_or_defer(Terminated())  # deferred while a record is being written (patrolbot.interrupts)


def _on_sigint(signum, frame):  # noqa: ARG001
    raise_or_defer(KeyboardInterrupt())


_INVALID_CHOICE = re.compile(r"invalid choice: '(?P<given>[^']*)' \(choose from (?P<choices>.*)\)$")


def did_you_mean(message: str) -> str:
    """An argparse "invalid choice" message with the closest choice suggested ("did you mean
    'run'?") instead of the whole list, when one is close; the message as it was otherwise."""
    m = _INVALID_CHOICE.search(message)
    if m is None:
        return message
    choices = re.findall(r"'([^']*)'", m.group("choices"))
    given = m.group("given")
    by_case = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(given.lower(), list(by_case), n=1, cutoff=0.6)
    if not close:
        return message
    return f"{message[:m.start()]}invalid choice: '{given}' (did you mean '{by_case[close[0]]}'?)"


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line, like every other error (no usage block), and a
    "did you mean" for a mistyped command or choice."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {did_you_mean(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="patrolbot",
        description="PatrolBot driver service: ARCOS driver, sliding-mode controller, emulator, telemetry.\n"
                    "New here? Start with `patrolbot demo` (more under \"where to start\" below).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"patrolbot {__version__}")
    parser.add_argument("--log-level", default="WARNING", choices=LOG_LEVELS, help=LOG_LEVEL_HELP)
    parser.add_argument("--configs", metavar="DIR", default=None, help=CONFIGS_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for _name, register in SUBCOMMANDS:
        register(sub)
    for p in _all_subparsers(sub):  # `patrolbot run --configs DIR ...` works as well as before it
        # SUPPRESS: a subcommand without the option must not reset the value given before it
        p.add_argument("--log-level", default=argparse.SUPPRESS, choices=LOG_LEVELS, help=LOG_LEVEL_HELP)
        p.add_argument("--configs", metavar="DIR", default=argparse.SUPPRESS, help=CONFIGS_HELP)
    return parser


def _all_subparsers(sub: argparse._SubParsersAction) -> list[argparse.ArgumentParser]:
    """Every subcommand's parser, nested ones too (`log info`, `configs show`)."""
    out: list[argparse.ArgumentParser] = []
    for p in dict.fromkeys(sub.choices.values()):
        out.append(p)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                out += _all_subparsers(action)
    return out


def take_signals(command: str) -> Any:
    """Install the CLI's SIGTERM and SIGINT handlers for `command`; the SIGINT handler it replaced
    (None if it kept it). An ignored SIGINT stays ignored unless the command moves a robot."""
    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
        current = signal.getsignal(signal.SIGINT)
        if current is signal.default_int_handler or command in MOVES_ROBOT:
            return signal.signal(signal.SIGINT, _on_sigint)
    except ValueError:  # not in the main thread (tests calling main())
        pass
    return None


# A list of numbers that starts with a minus sign (`--start -1,0,90`, `--initial-error -0.1,0,0`):
# argparse takes it for an option (only a single negative number is recognised as a value).
_NUMBER_LIST = re.compile(r"^-\d*\.?\d+(?:[eE][-+]?\d+)?(?:,-?\d*\.?\d+(?:[eE][-+]?\d+)?)+$")


def glue_number_lists(argv: list[str]) -> list[str]:
    """`--flag -1,0,90` -> `--flag=-1,0,90`, so that a coordinate list with a negative first value
    is read as the flag's value, not as an unknown option."""
    out: list[str] = []
    for arg in argv:
        prev = out[-1] if out else ""
        if _NUMBER_LIST.match(arg) and prev.startswith("--") and "=" not in prev and prev != "--":
            out[-1] = f"{prev}={arg}"
        else:
            out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(glue_number_lists(sys.argv[1:] if argv is None else list(argv)))
    logging.basicConfig(
        level=getattr(logging, args.log_level), stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    previous_sigint = take_signals(args.command)
    previous_configs = None
    try:
        previous_configs = use_configs_dir(args.configs)
        return int(args.func(args) or 0)
    except PatrolbotError as exc:
        print(f"patrolbot {args.command}: error: {exc}", file=sys.stderr)
        return exit_code(exc)
    except Terminated:
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return 0
    finally:
        use_configs_dir(previous_configs)  # main() called in-process (tests) leaves no trace
        if previous_sigint is not None:
            signal.signal(signal.SIGINT, previous_sigint)


def entry() -> NoReturn:
    """The `patrolbot` program: `main()`, then the exit handlers, then the process ends without the
    interpreter's finalisation. Zenoh runs native threads that call back into Python (subscribers,
    queryables, liveliness); one that does so while the interpreter is being torn down is ended by
    Python in a way the native code cannot unwind through, and the process aborts ("FATAL:
    exception not rethrown", SIGABRT) after a clean shutdown. Everything of ours is closed by then:
    the sessions, the logs (closed by their commands), the hub (an exit handler)."""
    code = main()
    try:
        atexit._run_exitfuncs()
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
    except BrokenPipeError:
        pass
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
