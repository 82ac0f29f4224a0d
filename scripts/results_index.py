"""Rewrite the README's headline table and docs/results/README.md from the stored results.

python scripts/results_index.py          # rewrite both
python scripts/results_index.py --check  # exit 1 if either differs from what the stored results give
"""

import argparse
import sys
from pathlib import Path

from lerobot_safari.experiments.headline import readme_with_headline, results_index

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    targets = {
        ROOT / "README.md": readme_with_headline((ROOT / "README.md").read_text(), ROOT / "docs" / "results"),
        ROOT / "docs" / "results" / "README.md": results_index(ROOT / "docs" / "results"),
    }
    stale = [path for path, text in targets.items() if not path.exists() or path.read_text() != text]
    if args.check:
        for path in stale:
            print(f"{path.relative_to(ROOT)} differs from the stored results", file=sys.stderr)
        sys.exit(1 if stale else 0)
    for path in stale:
        path.write_text(targets[path])
        print(f"rewrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
