"""safari-quickstart: record demos, train SAFARI, calibrate, compare hybrid acting with plain BC.

safari-quickstart                      # the embedded default, Fetch pick-and-place, ~minutes on 2 CPUs
safari-quickstart --n_seeds=5 --policy.beta=0.1
"""

import logging

from lerobot.configs import parser

from lerobot_safari.cli.common import run_cli
from lerobot_safari.experiments.quickstart import QuickstartConfig, run_quickstart


@parser.wrap()
def quickstart_cli(cfg: QuickstartConfig) -> None:
    run_quickstart(cfg)


def main() -> None:
    run_cli("safari-quickstart", quickstart_cli, logging.WARNING)


if __name__ == "__main__":
    main()
