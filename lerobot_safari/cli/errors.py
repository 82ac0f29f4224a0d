"""Misuse of a command ends in one line that says what to change, not a traceback."""

import os
import sys
from collections.abc import Callable

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, ConnectionError, KeyError)


def run_with_clean_errors(prog: str, command: Callable[[], None]) -> None:
    """Run a CLI; a user error (bad flag value, missing folder, absent device) prints `prog: error: ...`
    and exits with code 1. SAFARI_TRACEBACK=1 shows the full traceback instead."""
    from draccus.utils import ParsingError

    try:
        command()
    except ParsingError as e:  # draccus wraps a config's __post_init__ ValueError: report that one
        cause = e.__cause__ or e.__context__
        if os.environ.get("SAFARI_TRACEBACK") == "1" or not isinstance(cause, USER_ERRORS):
            raise
        print(f"{prog}: error: {' '.join(str(cause).split())}", file=sys.stderr)
        sys.exit(1)
    except USER_ERRORS as e:
        if os.environ.get("SAFARI_TRACEBACK") == "1":
            raise
        message = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
        print(f"{prog}: error: {' '.join(message.split())}", file=sys.stderr)
        sys.exit(1)
