"""A coordinate list that starts with a minus sign is a flag's value on the command line."""

from __future__ import annotations

import pytest

from patrolbot.cli import build_parser, glue_number_lists

RUN = ["run", "sim://", "--trajectory", "fig5"]


@pytest.mark.parametrize(("argv", "flag", "value"), [
    ([*RUN, "--map", "room", "--start", "-1,-1.5,0"], "start", "-1,-1.5,0"),
    ([*RUN, "--initial-error", "-0.1,0.05,-5"], "initial_error", "-0.1,0.05,-5"),
    (["run", "tcp://127.0.0.1:8101", "--trajectory", "fig5", "--map", "room", "--map-pose", "-2.5,1,180"],
     "map_pose", "-2.5,1,180"),
    (["drive", "sim://", "--wheels", "-200,200", "--duration", "1"], "wheels", "-200,200"),
    (["sim", "--map", "room", "--start", "-1e0,0,0"], "start", "-1e0,0,0"),
])
def test_a_negative_first_value_is_the_flags_value(argv, flag, value):
    args = build_parser().parse_args(glue_number_lists(argv))
    assert getattr(args, flag) == value


def test_other_arguments_are_left_as_they_are():
    argv = ["run", "sim://", "--vel", "-200", "--start=-1,0,0", "-x", "-1,0", "--", "-1,0,0"]
    # a single negative number (argparse reads it), a flag already glued, a short option's value
    # and anything after `--` stay as they are
    assert glue_number_lists(argv) == argv
