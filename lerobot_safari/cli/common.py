"""What every SAFARI command does the same way: quiet logging, no per-episode "Map" bars, and misuse that ends
in one line saying what to change, not a traceback."""

import errno
import logging
import os
import sys
from collections.abc import Callable

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, ConnectionError, KeyError)
DISK_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def one_line(error: BaseException) -> str:
    message = str(error.args[0]) if isinstance(error, KeyError) and error.args else str(error)
    return " ".join(message.split())


def interrupted(error: BaseException) -> bool:
    """Whether `error` was raised while a KeyboardInterrupt was being handled (its context chain has one)."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__context__
    return False


def run_with_clean_errors(prog: str, command: Callable[[], None]) -> None:
    """Run a CLI; a user error (bad flag value, missing folder, absent device) or a full disk prints
    `prog: error: ...` and exits with code 1. SAFARI_TRACEBACK=1 shows the full traceback instead."""
    from draccus.utils import ParsingError

    try:
        command()
    except KeyboardInterrupt:  # Ctrl-C, or Esc next to a robot
        print(
            f"{prog}: stopped; every committed episode is on disk (--resume=true continues)", file=sys.stderr
        )
        sys.exit(130)
    except Exception as e:
        if interrupted(e):  # Ctrl-C, then an error while cleaning up after it: still a stop
            print(
                f"{prog}: stopped; every committed episode is on disk (--resume=true continues)",
                file=sys.stderr,
            )
            sys.exit(130)
        if os.environ.get("SAFARI_TRACEBACK") == "1":
            raise
        if isinstance(e, ParsingError) and isinstance(e.__cause__ or e.__context__, USER_ERRORS):
            e = e.__cause__ or e.__context__  # draccus wraps a config's __post_init__ ValueError
        if isinstance(e, OSError) and e.errno in DISK_FULL:
            where = f": {e.filename}" if e.filename else ""
            print(
                f"{prog}: error: the disk is full ({e.strerror}{where}); every episode committed before this one "
                "is intact. Free some space and run again with --resume=true.",
                file=sys.stderr,
            )
            sys.exit(1)
        if isinstance(e, USER_ERRORS):
            print(f"{prog}: error: {one_line(e)}", file=sys.stderr)
            sys.exit(1)
        raise


def run_cli(prog: str, command: Callable[[], None], level: int = logging.INFO) -> None:
    """The `main()` of every SAFARI command: logging at `level` (LeRobot's torchcodec-fallback notice
    silenced), the datasets library's progress bars off (one "Map" bar per committed or loaded episode
    otherwise), LeRobot's third-party plugins imported (`lerobot_env_*`, `lerobot_robot_*`, ...: a user's env type and
    its expert), then `command` under `run_with_clean_errors`. (The studies' console scripts pin the CPU
    kernels before this module is imported: `lerobot_safari.cli.launch`.)"""
    from lerobot.utils.import_utils import register_third_party_plugins

    from lerobot_safari import register
    from lerobot_safari.quiet import silence_dataset_progress

    register()  # every SAFARI type a command may parse or load
    register_third_party_plugins()  # as LeRobot's commands do: every installed lerobot_env_* (and its expert), ...
    logging.basicConfig(level=level)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    silence_dataset_progress()
    run_with_clean_errors(prog, command)
