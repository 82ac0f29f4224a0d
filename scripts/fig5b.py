"""Fig. 5B: failure-prediction F1 and steps-to-predict against imagined steps T (experiments.fig5b).

python scripts/fig5b.py                    # 5 seeds, T in {0, 1, 2, 5, 10} -> docs/results/fig5b/
"""

import logging

import datasets
from lerobot.configs import parser

from lerobot_safari.experiments.fig5b import Fig5BConfig, run_fig5b


@parser.wrap()
def main(cfg: Fig5BConfig) -> None:
    run_fig5b(cfg)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    datasets.disable_progress_bars()
    main()
