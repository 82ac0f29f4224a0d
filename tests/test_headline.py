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


def test_the_readme_is_a_front_door_of_at_most_250_lines_of_at_most_120_characters():
    lines = (REPO / "README.md").read_text().splitlines()
    assert (
        len(lines) <= 250 and [line for line in lines if len(line.encode()) > 120] == []
    )  # bytes, as a pager counts


def test_the_headline_is_grouped_by_the_question_each_result_answers():
    table = headline_markdown(RESULTS)
    questions = [line for line in table.splitlines() if line.startswith("**Does")]
    assert [q.split("?")[0] for q in questions] == [
        "**Does asking beat passive demos (PL) and full expert demos (ZERO)",
        "**Does hybrid acting (eq. 1) beat BC",
        "**Does the judge beat a kNN distance and a person taking over at random",
        "**Does u predict SAFARI's own failures",
    ]
    # each asking row answers both controls for its task; every link is a reference defined once below
    pick = next(line for line in table.splitlines() if line.startswith("| pick-place | paper's |"))
    assert pick.count(" (") == 2 and pick.endswith("| [1] |")
    assert "[1]: docs/results/table1/safari_fetch_pick_place/results.md" in table.splitlines()


def test_a_changed_stored_seed_changes_the_headline(tmp_path):
    root = tmp_path / "docs" / "results"
    shutil.copytree(RESULTS, root, ignore=shutil.ignore_patterns("*.npz", "*.png"))
    before = headline_markdown(root)
    seed = root / "table1" / "safari_fetch_pick_place" / "seed_000.json"
    data = json.loads(seed.read_text())
    data["methods"]["al"]["success"] = 1.0  # AL solves every test start of seed 0
    seed.write_text(json.dumps(data))
    after = headline_markdown(root)
    row = next(line for line in after.splitlines() if line.startswith("| pick-place | paper's |"))
    assert after != before and row != next(
        x for x in before.splitlines() if x.startswith("| pick-place | paper's |")
    )


def test_an_incomplete_run_counts_as_run_and_its_exclusion_is_a_labelled_sensitivity_row():
    table = headline_markdown(RESULTS)
    stack = [line for line in table.splitlines() if line.startswith("| 2-cube stack | paper's")]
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

    def push_rows() -> tuple[list[str], str]:
        table = headline_markdown(root)
        return [x for x in table.splitlines() if x.startswith("| push, camera |")], table

    def source(row: str, table: str) -> str:
        ref = row.rsplit("| ", 1)[1].strip(" |")
        return next(x for x in table.splitlines() if x.startswith(f"{ref}: ")).split(": ", 1)[1]

    running, table = (
        push_rows()
    )  # seed files but no table yet: the 5-seed rows stay, named by the method they ran
    assert len(running) == 4 and all("| 5 |" in x and "full_power" not in source(x, table) for x in running)
    assert all("| restart, γ = " in x for x in running)  # its gamma_method: al_restart
    (full / "results.md").write_text("the table\n")
    rows, table = (
        push_rows()
    )  # both gates of the full-power table against PL and ZERO, one row per gate and γ
    assert len(rows) == 4 and all(
        "| 3 |" in x and source(x, table) == "docs/results/table2/full_power/results.md" for x in rows
    )
    seeds = [json.loads((full / f"seed_{k:03d}.json").read_text())["methods"] for k in zero_success]
    for gate, label in (("al", "paper's"), ("al_restart", "restart")):
        gap = (
            sum(100 * (s[f"{gate}_gamma_0.8"]["success"] - s["zero_gamma_0.8"]["success"]) for s in seeds) / 3
        )
        row = next(x for x in rows if x.startswith(f"| push, camera | {label}, γ = 0.8 |"))
        assert row.split(" | ")[5].startswith(f"{gap:+.1f} (")  # the AL − ZERO column


def test_the_fresh_judge_table_shows_the_chosen_judge_paired_against_each_score_once_its_run_is_complete(
    tmp_path,
):
    from lerobot_safari.experiments.headline import fresh_judge_table

    root = tmp_path / "results"
    folder = root / "judge_fresh" / "safari_fetch_pick_place"
    folder.mkdir(parents=True)

    def entry(auc):
        return {"auroc_first_20": auc, "stop": {"in_time": 0.5, "false_stops": 0.1}}

    seeds = [{"seed": 10 + k, "actors": {"actor": {"scores": {"u_band": entry(0.8 + 0.05 * k), "u_bc": entry(0.7),
                                                             "knn": entry(0.75)}}}} for k in range(3)]  # fmt: skip
    (folder / "results.md").write_text("#\n")
    (folder / "results.json").write_text(json.dumps({"chosen": None, "seeds": seeds}))
    assert fresh_judge_table(root) == []  # written before a choice existed: not the fresh test
    (folder / "results.json").write_text(json.dumps({"chosen": "u_band", "seeds": seeds}))
    rows = [line for line in fresh_judge_table(root) if line.startswith("| ")][1:]  # past the header
    assert (
        rows[0].startswith("| pick-place, ACT, seeds 10-12 [") and "| u's band (chosen) | 0.85 (" in rows[0]
    )
    # the chosen judge's AUROC minus u's, paired by seed: 0.10, 0.15, 0.20
    assert (
        "| u | 0.70 (0.70 .. 0.70) | +0.15 (" in rows[1]
        and "| kNN distance | 0.75 (0.75 .. 0.75) | +0.10 (" in rows[2]
    )
    # its successor run complete (judge_fresh2): the first attempt is shown beside the table, not in it
    successor = root / "judge_fresh2" / "safari_fetch_pick_place"
    successor.mkdir(parents=True)
    (successor / "results.md").write_text("#\n")
    later = [{**s, "seed": s["seed"] + 10} for s in seeds]
    (successor / "results.json").write_text(json.dumps({"chosen": "u_bc", "seeds": later}))
    table = fresh_judge_table(root)
    rows = [line for line in table if line.startswith("| ")][1:]
    assert rows[0].startswith("| pick-place, ACT, seeds 20-22 [") and "| u (chosen) | 0.70 (" in rows[0]
    assert not any("seeds 10-12" in row for row in rows)
    at = next(
        i for i, line in enumerate(table) if line.startswith("Superseded: pick-place, ACT, seeds 10-12 [")
    )
    assert table[at + 1].startswith("warned before no return 50 (50 .. 50) %, false stops 10 (10 .. 10) %")


def test_the_fresh_dagger_rows_name_their_seeds_and_set_the_judges_false_alarms_beside_randoms(tmp_path):
    from lerobot_safari.experiments import headline

    folder = tmp_path / "judge_fresh" / "dagger" / "safari_fetch_pick_place"
    folder.mkdir(parents=True)

    def arm(success, alarms):
        return {"success": success, "false_alarms_per_100_episodes": alarms}

    for k, (judge, random) in enumerate(((0.70, 0.60), (0.80, 0.60), (0.60, 0.60)), start=10):
        seed = {"seed": k, "arms": {"judge": arm(judge, 4.0 + k), "random": arm(random, 20.0)}}
        (folder / f"seed{k}.json").write_text(json.dumps(seed))
    assert headline.dagger_rows(tmp_path) == ([], [])  # no report written yet: a run in progress
    (folder / "results.md").write_text("#\n")
    headline.LINKS = headline.Links()
    rows, notes = headline.dagger_rows(tmp_path)
    # judge - random by seed: +10, +20, 0 points
    assert rows[0].startswith("| judge (fresh seeds 10-12) − random takeovers | pick-place | 3 | +10.0 (")
    assert notes == ["False alarms per 100 episodes, pick-place (fresh seeds 10-12): judge 15.0 (12.5 .. 17.5),",
                     "random takeovers 20.0 (20.0 .. 20.0) (the goal: the judge at most half of random's)."]  # fmt: skip


def test_mean_ci_shows_a_bound_that_rounds_to_zero_as_0_not_minus_0():
    from lerobot_safari.experiments.headline import mean_ci

    # 0.2 ± t(0.975, 2) · 0.1 / √3 = 0.2 ± 0.248: the low bound -0.048 rounds to 0 whole, shown "0", never "-0"
    assert mean_ci([0.1, 0.2, 0.3], 1, 0) == "0 (0 .. 0)"
    assert mean_ci([0.1, 0.2, 0.3], 1, 2) == "0.20 (-0.05 .. 0.45)"
    assert mean_ci([0.04, 0.05, 0.06], 100, 0) == "5 (3 .. 7)"  # 5 ± 2.48
    assert mean_ci([-0.002], 100, 0) == "0" and mean_ci([-0.001], 100, 1) == "-0.1"
