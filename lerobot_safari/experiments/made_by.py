"""The command that made a study's results, as its results files record it (the one front door)."""

import sys


def made_by() -> str:
    """`safari-experiment` and this process's arguments: every study runs through that command."""
    return " ".join(["safari-experiment", *sys.argv[1:]])
