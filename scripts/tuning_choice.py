"""Choose a setting among tuning candidates by a rule fixed before they ran: the candidate with the highest mean
success of --runs over its seeds wins; within --margin points of the best, the one listed first (nearer the
config as it stands). A candidate without every one of --n_seeds seeds, or without a run, is not chosen.

python scripts/tuning_choice.py DIR_A DIR_B DIR_C --runs al_gamma_0.5 al_gamma_0.8 \
    --report al_restart_gamma_0.5 al_restart_gamma_0.8 --n_seeds 3 --margin 2 --output OUT.md   # + OUT.json
"""

import argparse
import json
import shlex
import sys
from pathlib import Path

from lerobot_safari.experiments.demos import tuning_choice
from lerobot_safari.experiments.stats import mean_and_se


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "folders", type=Path, nargs="+", help="one results folder per candidate, nearest first"
    )
    parser.add_argument("--runs", nargs="+", required=True, help="the runs the rule averages")
    parser.add_argument("--report", nargs="*", default=[], help="runs shown beside them, not chosen on")
    parser.add_argument("--n_seeds", type=int, required=True)
    parser.add_argument("--margin", type=float, default=2.0, help="points within which the nearer one wins")
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    missing = [str(f) for f in args.folders if not f.is_dir()]
    if missing:
        parser.error(f"candidate folders not found: {missing}")
    result = tuning_choice(args.folders, args.runs, args.n_seeds, args.margin)
    command = shlex.join(["python", "scripts/tuning_choice.py", *sys.argv[1:]])
    shown = [*args.runs, *args.report]
    lines = [f"| candidate | seed | {' | '.join(shown)} |", f"|---|---|{'---|' * len(shown)}"]
    for name, seeds in result["seeds"].items():
        for k, r in sorted(seeds.items()):
            lines.append(
                f"| {name} | {k} | " + " | ".join(f"{r[x]:.0f}" if x in r else "—" for x in shown) + " |"
            )
        held = [[r[x] for r in seeds.values() if x in r] for x in shown]
        means = [("**{:.1f}** ± {:.1f}".format(*mean_and_se(v))) if v else "—" for v in held]
        lines.append(f"| **{name}** | mean ± se | " + " | ".join(means) + " |")
    rule = ", ".join(
        f"{n} {m:.1f}" if m is not None else f"{n} not complete" for n, m in result["rule_means"].items()
    )
    short = [n for n, m in result["rule_means"].items() if m is None]
    final = (
        f" (among the complete ones; final once {', '.join(short)} ran or were abandoned)" if short else ""
    )
    lines += [
        "",
        f"Success in % of each seed's own test starts. Rule: the mean of {', '.join(args.runs)} over "
        f"{args.n_seeds} seeds; within {args.margin:g} points of the best, the candidate listed first: {rule}. "
        f"**Chosen: {result['chosen'] or 'none (no candidate complete)'}**{final}.",
        "",
        f"Made by: `{command}`",
    ]
    md = "\n".join(lines) + "\n"
    print(md)
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(md)
        args.output.with_suffix(".json").write_text(json.dumps({"command": command, **result}, indent=2))


if __name__ == "__main__":
    main()
