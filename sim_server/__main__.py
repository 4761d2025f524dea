"""`python -m sim_server ARGS` is `patrolbot sim ARGS`."""

import sys

from patrolbot.cli import main

sys.exit(main(["sim", *sys.argv[1:]]))
