"""safari-experiment: every study of the paper and of this package, one command each (configs in configs/).

safari-experiment --config_path=configs/table1_pick_place.yaml --workers=2  # Table I + Fig. 5C, pick-place
safari-experiment --config_path=configs/fig5a_pick_place.yaml              # Fig. 5A (success vs gamma)
safari-experiment --config_path=configs/table2_full_push_vision.yaml      # Table II (every method x gamma)
safari-experiment --config_path=configs/fig5b_pick_place.yaml              # Fig. 5B (failure prediction vs T)
safari-experiment --config_path=configs/hybrid_pick_place.yaml --phase=test  # hybrid vs BC (Table III)
safari-experiment --config_path=configs/table1_pick_place.yaml --quick=true --output_dir=/tmp/smoke

The config file names its study (`study:`, or `experiment:` for Table I / Fig. 5A / Table II); flags after it
override its fields. Resumable where the study is (Table I and its kin: per seed and per method).
"""

import sys

from lerobot.configs import parser

from lerobot_safari.cli.common import run_cli
from lerobot_safari.experiments.studies import load_study, study_of


def config_path_arg(argv: list[str]) -> str | None:
    for i, arg in enumerate(argv):
        if arg.startswith("--config_path="):
            return arg.split("=", 1)[1]
        if arg == "--config_path" and i + 1 < len(argv):
            return argv[i + 1]
    return None


def experiment_cli() -> None:
    path = config_path_arg(sys.argv[1:])
    config_class, runner = load_study(study_of(path) if path else "table1")

    @parser.wrap()
    def run(cfg: config_class) -> None:
        runner(cfg)

    run()


def main() -> None:
    run_cli("safari-experiment", experiment_cli)


if __name__ == "__main__":
    main()
