"""SIGKILL safari-record (passive, dart, active) at random moments; check and resume (experiments.crash_study).

python scripts/crash_study.py                      # 20 kills per mode -> docs/results/crash/results.json
python scripts/crash_study.py --kills=3 --modes='[active]' --output=outputs/crash.json
"""

import logging

from lerobot.configs import parser

from lerobot_safari.experiments.crash_study import CrashStudyConfig, run_crash_study


@parser.wrap()
def main(cfg: CrashStudyConfig) -> None:
    run_crash_study(cfg)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
