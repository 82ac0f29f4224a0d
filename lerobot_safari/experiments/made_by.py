"""The command that made a study's results, as its results files record it (the one front door)."""

import shlex
import sys


def made_by() -> str:
    """`safari-experiment` and this process's arguments, shell-quoted (a JSON field stays one argument): every
    study runs through that command."""
    return shlex.join(["safari-experiment", *sys.argv[1:]])
