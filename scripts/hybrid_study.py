"""Hybrid acting vs BC across planner variants (thin wiring over experiments.hybrid_study).

python scripts/hybrid_study.py --phase=tune                  # choose on starts 2000+
python scripts/hybrid_study.py --phase=test --n_seeds=10 '--variants=[residual_traj_b0.1_trust]'
"""

import logging

import datasets
from lerobot.configs import parser

from lerobot_safari.experiments.hybrid_study import HybridStudyConfig, run_hybrid_study


@parser.wrap()
def main(cfg: HybridStudyConfig) -> None:
    run_hybrid_study(cfg)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    datasets.disable_progress_bars()
    main()
