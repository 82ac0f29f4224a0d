"""Query-step distribution and recording speed of every gate (thin wiring over experiments.gate_study).

    python scripts/active_gate_study.py                                   # pick-place, all gates
    python scripts/active_gate_study.py --env.type=safari_fetch_stack --initial_demos=50 \\
        --active_demos=20 --retrain_every=4
"""

import logging

import datasets
from lerobot.configs import parser

from lerobot_safari.experiments.gate_study import GateStudyConfig, run_gate_study


@parser.wrap()
def main(cfg: GateStudyConfig) -> None:
    run_gate_study(cfg)


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    datasets.disable_progress_bars()
    main()
