"""Pair two experiments seed by seed, run by run (e.g. Table II with SAFARI's gate vs the ZERO control).

python scripts/compare_experiments.py A_DIR B_DIR [--output OUT.md]   # writes OUT.md and OUT.json
python scripts/compare_experiments.py A_DIR B_DIR --pair al_restart:zero   # A's al_restart vs B's zero
"""

import argparse
import json
import sys
from pathlib import Path

from lerobot_safari.experiments.demos import compare_experiments


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("a_dir", type=Path)
    parser.add_argument("b_dir", type=Path)
    parser.add_argument("--output", type=Path, default=None)
    parser.add_argument(
        "--pair", action="append", default=None, metavar="A_RUN:B_RUN",
        help="pair A's run A_RUN with B's run B_RUN (repeatable); default: every run name both hold",
    )  # fmt: skip
    args = parser.parse_args()
    pairs = None
    if args.pair:
        bad = [p for p in args.pair if p.count(":") != 1 or "" in p.split(":")]
        if bad:
            parser.error(f"--pair expects A_RUN:B_RUN, got {bad}")
        pairs = [tuple(p.split(":")) for p in args.pair]
    result = compare_experiments(args.a_dir, args.b_dir, pairs)
    command = " ".join(["python scripts/compare_experiments.py", *sys.argv[1:]])
    lines = [
        f"A = `{args.a_dir}`, B = `{args.b_dir}`, paired by seed (same test starts).",
        "",
        "| run | seeds | solved A | solved B | A wins | A loses | A − B, points (± SE) | 95% t-CI |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run, c in result.items():
        lines.append(
            f"| {run} | {len(c['seeds'])} | {c['solved_a']} | {c['solved_b']} | {c['wins_pct']:.0f} % | "
            f"{c['losses_pct']:.0f} % | {c['mean_diff']:+.1f} ± {c['se']:.1f} | "
            f"{c['ci95_low']:+.1f} .. {c['ci95_high']:+.1f} |"
        )
    md = "\n".join(lines) + f"\n\nMade by: `{command}`\n"
    print(md)
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(md)
        args.output.with_suffix(".json").write_text(
            json.dumps({"command": command, "runs": result}, indent=2)
        )


if __name__ == "__main__":
    main()
