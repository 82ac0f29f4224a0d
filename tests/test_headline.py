"""Every number the README's headline table shows comes from the stored results, by code."""

import json
import shutil
from pathlib import Path

from lerobot_safari.experiments.headline import (
    HEADLINE_END,
    HEADLINE_START,
    headline_markdown,
    readme_with_headline,
    results_index,
)

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results"


def test_the_readme_headline_and_the_results_index_are_what_the_stored_results_give():
    readme = (REPO / "README.md").read_text()
    assert readme.count(HEADLINE_START) == 1 and readme.count(HEADLINE_END) == 1
    assert readme == readme_with_headline(readme, RESULTS), "run: python scripts/results_index.py"
    assert (RESULTS / "README.md").read_text() == results_index(RESULTS), (
        "run: python scripts/results_index.py"
    )


def test_the_readme_is_a_front_door_of_at_most_250_lines():
    assert len((REPO / "README.md").read_text().splitlines()) <= 250


def test_a_changed_stored_seed_changes_the_headline(tmp_path):
    root = tmp_path / "docs" / "results"
    shutil.copytree(RESULTS, root, ignore=shutil.ignore_patterns("*.npz", "*.png"))
    before = headline_markdown(root)
    seed = root / "table1" / "safari_fetch_pick_place" / "seed_000.json"
    data = json.loads(seed.read_text())
    data["methods"]["al"]["success"] = 1.0  # AL solves every test start of seed 0
    seed.write_text(json.dumps(data))
    after = headline_markdown(root)
    row = next(line for line in after.splitlines() if line.startswith("| AL − PL | pick-place"))
    assert after != before and row != next(
        x for x in before.splitlines() if x.startswith("| AL − PL | pick-place")
    )


def test_an_incomplete_run_counts_as_run_and_its_exclusion_is_a_labelled_sensitivity_row():
    table = headline_markdown(RESULTS)
    stack = [line for line in table.splitlines() if line.startswith("| AL − PL | 2-cube stack")]
    assert len(stack) == 2 and "| 12 |" in stack[0] and "sensitivity" in stack[1] and "| 11 |" in stack[1]


def test_the_push_rows_move_to_the_full_power_table_once_its_command_wrote_results_md(tmp_path):
    root = tmp_path / "docs" / "results"
    shutil.copytree(RESULTS, root, ignore=shutil.ignore_patterns("*.npz", "*.png"))
    full = root / "table2" / "full_power"
    shutil.rmtree(full)  # the seeds stored so far give way to three seeds of its layout, made up here
    full.mkdir(parents=True)
    zero_success = {12: 0.2, 13: 0.4, 14: 0.3}
    for (
        k,
        zero,
    ) in zero_success.items():  # three seeds of the full-power layout: every method x gamma, one file
        data = json.loads(
            (RESULTS / "table2_tune" / "full_power" / "as_configured" / f"seed_{k:03d}.json").read_text()
        )
        for gamma in ("0.5", "0.8"):
            data["methods"][f"zero_gamma_{gamma}"] = {**data["methods"][f"al_gamma_{gamma}"], "success": zero}
        (full / f"seed_{k:03d}.json").write_text(json.dumps(data))

    def push_rows() -> list[str]:
        return [x for x in headline_markdown(root).splitlines() if "| push, 32x32 camera |" in x]

    running = push_rows()  # seed files but no table yet: the 5-seed rows stay, named by the method they ran
    assert len(running) == 4 and all("| 5 |" in x and "full_power" not in x for x in running)
    assert all(x.startswith("| AL (restart) − ") for x in running)  # its gamma_method: al_restart
    (full / "results.md").write_text("the table\n")
    rows = push_rows()  # both gates of the full-power table against PL and ZERO
    assert len(rows) == 8 and all(
        "| 3 |" in x and "(docs/results/table2/full_power/results.md)" in x for x in rows
    )
    seeds = [json.loads((full / f"seed_{k:03d}.json").read_text())["methods"] for k in zero_success]
    for gate, label in (("al", "AL"), ("al_restart", "AL (restart)")):
        gap = (
            sum(100 * (s[f"{gate}_gamma_0.8"]["success"] - s["zero_gamma_0.8"]["success"]) for s in seeds) / 3
        )
        row = next(x for x in rows if x.startswith(f"| {label} − ZERO, γ = 0.8 |"))
        assert row.split(" | ")[3].startswith(f"{gap:+.1f} (")
