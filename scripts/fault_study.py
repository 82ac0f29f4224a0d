"""Faults injected mid-episode: caught failures vs false stops (thin wiring over experiments.fault_study).

python scripts/fault_study.py                      # 3 seeds -> docs/results/faults/
"""

import logging

import datasets
from lerobot.configs import parser

from lerobot_safari.experiments.fault_study import FaultStudyConfig, run_fault_study


@parser.wrap()
def main(cfg: FaultStudyConfig) -> None:
    run_fault_study(cfg)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    datasets.disable_progress_bars()
    main()
