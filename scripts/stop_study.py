"""The stop, measured: factor vs conformal thresholds for trained SAFARI policies (experiments.stop_study).

python scripts/stop_study.py outputs/quickstart/policy_seed0 outputs/quickstart/policy_seed1 \
    outputs/quickstart/policy_seed2 --output_dir docs/results/stop
"""

import argparse
import shlex
import sys
from pathlib import Path

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.experiments.stop_study import run_stop_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "policies", type=Path, nargs="+", help="calibrated SAFARI policy folders (policy k: seed k)"
    )
    parser.add_argument("--perturb_steps", type=int, default=10)
    parser.add_argument("--n_validation", type=int, default=50)
    parser.add_argument("--n_test", type=int, default=50)
    parser.add_argument("--false_stop_rate", type=float, default=0.1)
    parser.add_argument("--output_dir", type=Path, default=Path("docs/results/stop"))
    args = parser.parse_args()
    command = "python scripts/stop_study.py " + shlex.join(sys.argv[1:])
    out = run_stop_study(
        args.policies, SafariFetchPickPlaceEnv(perturb_steps=args.perturb_steps), args.output_dir,
        args.n_validation, args.n_test, args.false_stop_rate, command,
    )  # fmt: skip
    print((args.output_dir / "results.md").read_text())
    print(f"results: {args.output_dir} ({len(out['policies'])} policies)")


if __name__ == "__main__":
    main()
