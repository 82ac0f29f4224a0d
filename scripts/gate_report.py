"""Is the active gate's threshold right? Reads an active phase's folder (experiments.gate_report).

python scripts/gate_report.py DIR_active [--repo_id local/pp] [--output report.json]
"""

import argparse
import json
import sys
from pathlib import Path

from lerobot_safari.experiments.gate_report import gate_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("output_dir", type=Path, help="the active phase's folder (<dataset.root>_active)")
    parser.add_argument("--repo_id", default="local/safari_table1", help="the demos' repo id")
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    report = {
        "command": " ".join(["python scripts/gate_report.py", *sys.argv[1:]]),
        **gate_report(args.output_dir, args.repo_id),
    }
    print(json.dumps(report, indent=2))
    if args.output:
        args.output.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
