"""Which state dims make u large? (experiments.u_dims). Trains on a dataset's first episodes, runs BC, and
reports per episode the peak-u step and the dims with the largest DAE errors there.

python scripts/u_dims_report.py ROOT --env safari_sawyer_nut_peg --n_train 8 --n_heldout 2 [--output r.json]
"""

import argparse
import json
import sys
from pathlib import Path

from lerobot.envs.configs import EnvConfig

import lerobot_safari.envs  # noqa: F401  (registers the SAFARI envs)
from lerobot_safari.experiments.u_dims import u_dims_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("root", type=Path, help="a LeRobotDataset folder of expert demos")
    parser.add_argument("--repo_id", default="local/safari_table1")
    parser.add_argument("--env", default="safari_sawyer_nut_peg", help="a SAFARI env type")
    parser.add_argument("--perturb_steps", type=int, default=10)
    parser.add_argument("--n_train", type=int, default=8)
    parser.add_argument("--n_heldout", type=int, default=2)
    parser.add_argument("--steps", type=int, default=2000, help="training steps")
    parser.add_argument(
        "--first_start", type=int, default=3_000_000, help="outside the test and tuning starts"
    )
    parser.add_argument("--n_episodes", type=int, default=10)
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    env_cfg = EnvConfig.get_choice_class(args.env)(perturb_steps=args.perturb_steps)
    starts = list(range(args.first_start, args.first_start + args.n_episodes))
    report = {
        "command": " ".join(["python scripts/u_dims_report.py", *sys.argv[1:]]),
        **u_dims_report(args.root, args.repo_id, env_cfg, args.n_train, args.n_heldout, args.steps, starts),
    }
    print(json.dumps(report, indent=2))
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
