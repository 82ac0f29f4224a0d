"""The studies' console scripts (`safari-quickstart`, `safari-experiment`): pin the CPU kernels, then run.

The research harness runs from a checkout with the `experiments` extra (`pip install -e ".[experiments]"`, as
`scripts/setup_venv.sh` installs it): its configs and stored results live in the repository, not in the wheel.
"""

import importlib.util
import sys

from lerobot_safari.kernels import pin_cpu_kernels

HARNESS_EXTRA = ("submitit",)


def require_harness(prog: str) -> None:
    """A clear error when the harness's extra is not installed (a plain `pip install` of the plugin)."""
    missing = [name for name in HARNESS_EXTRA if importlib.util.find_spec(name) is None]
    if missing:
        print(
            f"{prog}: error: the research harness needs the 'experiments' extra (missing: {', '.join(missing)}); "
            'from a checkout of the repository: pip install -e ".[experiments]"',
            file=sys.stderr,
        )
        sys.exit(1)


def quickstart() -> None:
    pin_cpu_kernels()
    require_harness("safari-quickstart")
    from lerobot_safari.cli.quickstart import main

    main()


def experiment() -> None:
    pin_cpu_kernels()
    require_harness("safari-experiment")
    from lerobot_safari.cli.experiment import main

    main()
