"""safari-experiment: the paper's active-learning experiments, one command each (configs in configs/).

safari-experiment --config_path=configs/table1_pick_place.yaml             # Table I + Fig. 5C, pick-place
safari-experiment --config_path=configs/table1_stack.yaml --workers=2
safari-experiment --config_path=configs/fig5a_pick_place.yaml              # Fig. 5A (success vs gamma)
safari-experiment --config_path=configs/table1_pick_place.yaml --quick=true --output_dir=/tmp/smoke

Resumable: rerun the same command and the seeds whose result file exists are skipped.
"""

import logging

import datasets
from lerobot.configs import parser

from lerobot_safari.cli.errors import run_with_clean_errors
from lerobot_safari.experiments.table1 import ExperimentConfig, run_experiment


@parser.wrap()
def experiment_cli(cfg: ExperimentConfig) -> None:
    run_experiment(cfg)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)  # torchcodec fallback notice
    datasets.disable_progress_bars()
    run_with_clean_errors("safari-experiment", experiment_cli)


if __name__ == "__main__":
    main()
