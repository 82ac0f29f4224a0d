import json
import logging
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lerobot_safari.envs.configs import TEST_SEEDS
from lerobot_safari.experiments.demos import (
    METHODS,
    ExperimentConfig,
    check_reusable,
    final_train_seed,
    own_test_seeds,
    seed_runs,
    win_share,
)

REPO = Path(__file__).resolve().parents[1]


def test_each_experiment_seed_has_its_own_test_set_and_tuning_stays_outside():
    cfg = ExperimentConfig(n_seeds=20, n_test=50)
    sets = [set(own_test_seeds(cfg, k)) for k in range(20)]
    assert all(len(s) == 50 and s <= set(TEST_SEEDS) for s in sets)
    assert len(set().union(*sets)) == 20 * 50  # pairwise disjoint
    tune = ExperimentConfig(n_seeds=20, n_test=50, tune=True)
    assert not set(own_test_seeds(tune, 0)) & set(TEST_SEEDS)


def test_fig5a_runs_sweep_gamma_with_pl_at_zero():
    cfg = ExperimentConfig(experiment="fig5a", n_demos=20, n_heldout=1, gammas=[0.0, 0.5, 0.9])
    runs = seed_runs(cfg)
    assert [(m, n) for _, m, n in runs] == [("pl", 20), ("al", 10), ("al", 2)]
    restart = ExperimentConfig(
        experiment="fig5a", n_demos=20, n_heldout=1, gammas=[0.0, 0.5], gamma_method="al_restart"
    )
    assert [(m, n) for _, m, n in seed_runs(restart)] == [("pl", 20), ("al_restart", 10)]


def test_table2_runs_every_method_at_each_gamma_on_shared_initial_demos_and_pl_once():
    cfg = ExperimentConfig(
        experiment="table2", n_demos=20, n_heldout=1, gammas=[0.0, 0.5, 0.8], methods=["al", "zero", "dart"]
    )
    assert seed_runs(cfg) == [
        ("gamma_0", "pl", 20),
        ("al_gamma_0.5", "al", 10), ("zero_gamma_0.5", "zero", 10), ("dart_gamma_0.5", "dart", 10),
        ("al_gamma_0.8", "al", 4), ("zero_gamma_0.8", "zero", 4), ("dart_gamma_0.8", "dart", 4),
    ]  # fmt: skip


def test_a_stored_result_is_reused_without_a_warning_to_wade_through(tmp_path, caplog):
    from lerobot_safari.experiments.demos import check_reusable, run_settings

    cfg = ExperimentConfig()
    stored = {"method": "al", "settings": json.loads(json.dumps(run_settings(cfg, "al"), default=str))}
    with caplog.at_level(logging.WARNING):
        assert check_reusable(stored, cfg, "al", tmp_path) is stored
    assert [r.getMessage() for r in caplog.records] == []


def test_stored_results_are_reused_only_under_the_settings_they_depend_on(tmp_path):
    from lerobot_safari.experiments.demos import check_reusable, run_settings

    cfg = ExperimentConfig()
    stored = {"method": "al", "settings": json.loads(json.dumps(run_settings(cfg, "al"), default=str))}
    # The planner is never used (gates and tests act with the BC head): changing it keeps the result.
    cfg.policy.planner_samples, cfg.policy.beta = 32, 0.5
    assert check_reusable(stored, cfg, "al", tmp_path) is stored
    # What the result depends on is checked, and named.
    cfg.policy.imagination_horizon = 3
    with pytest.raises(ValueError, match=r"other settings \(policy\)"):
        check_reusable(stored, cfg, "al", tmp_path)
    with pytest.raises(ValueError, match=r"other settings \(n_demos\)"):
        check_reusable(stored, ExperimentConfig(n_demos=30), "al", tmp_path)
    # A Fig. 5A gamma made by one gate is not another gate's result, whatever its settings say.
    fig5a = ExperimentConfig(experiment="fig5a", n_heldout=1, gammas=[0.0, 0.75])
    gamma = {"method": "al", "settings": json.loads(json.dumps(run_settings(fig5a, "al"), default=str))}
    assert check_reusable(gamma, fig5a, "gamma_0.75", tmp_path) is gamma
    fig5a.gamma_method = "al_solved_pool"
    with pytest.raises(ValueError, match=r"made with method 'al', not 'al_solved_pool'"):
        check_reusable(gamma, fig5a, "gamma_0.75", tmp_path)
    # A policy field added after a result was stored, at its default value, keeps the result.
    cfg = ExperimentConfig()
    old = {"method": "al", "settings": json.loads(json.dumps(run_settings(cfg, "al"), default=str))}
    del old["settings"]["policy"]["dynamics_ensemble_size"]
    assert check_reusable(old, cfg, "al", tmp_path) is old
    cfg.policy.dynamics_ensemble_size = 5
    with pytest.raises(ValueError, match=r"other settings \(policy\)"):
        check_reusable(old, cfg, "al", tmp_path)
    # ... unless the field's default changed the code: a result from before state_std_floor was made without
    # the floor, so it is reused with --policy.state_std_floor=0 and refused under today's default.
    cfg = ExperimentConfig()
    old = {"method": "al", "settings": json.loads(json.dumps(run_settings(cfg, "al"), default=str))}
    del old["settings"]["policy"]["state_std_floor"]
    with pytest.raises(ValueError, match=r"other settings \(policy\)"):
        check_reusable(old, cfg, "al", tmp_path)
    cfg.policy.state_std_floor = 0.0
    assert check_reusable(old, cfg, "al", tmp_path) is old
    # The same for held-out frames left out of calibration: made with every frame kept (0), and it is only
    # the gate's, so a passive result stays valid under either value.
    cfg = ExperimentConfig()
    for method in ("al", "pl"):
        old = {"method": method, "settings": json.loads(json.dumps(run_settings(cfg, method), default=str))}
        del old["settings"]["policy"]["calibration_outlier_std"]
        if method == "al":
            with pytest.raises(ValueError, match=r"other settings \(policy\)"):
                check_reusable(old, cfg, method, tmp_path)
        else:
            assert check_reusable(old, cfg, method, tmp_path) is old
    cfg.policy.calibration_outlier_std = 0.0
    assert check_reusable(old, cfg, "pl", tmp_path) is old
    # The gate's threshold enters the active methods' results only.
    cfg = ExperimentConfig()
    passive = {"method": "pl", "settings": json.loads(json.dumps(run_settings(cfg, "pl"), default=str))}
    stored = {"method": "al", "settings": json.loads(json.dumps(run_settings(cfg, "al"), default=str))}
    cfg.policy.u_thr = 0.75
    assert check_reusable(passive, cfg, "pl", tmp_path) is passive
    with pytest.raises(ValueError, match=r"other settings \(policy\)"):
        check_reusable(stored, cfg, "al", tmp_path)


def test_table1_counts_strict_wins_only():
    assert win_share([5, 3, 4, 2], [4, 3, 5, 1]) == 50.0


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"methods": ["pl", "bogus"]}, "methods ['bogus'] are unknown"),
        ({"n_heldout": 10, "initial_demos": 10}, "need 0 < n_heldout < initial_demos"),
        ({"experiment": "fig5a", "gammas": [0.95], "n_demos": 20}, "gamma 0.95"),
        ({"n_seeds": 21, "n_test": 50}, "exceed the 1000 reserved test seeds"),
        ({"seeds": [3, 20], "n_test": 50}, "seeds up to 20 x n_test=50 exceed the 1000 reserved test seeds"),
        ({"seeds": [3, 3]}, "seeds must be distinct and >= 0, got [3, 3]"),
        ({"experiment": "fig5a", "gamma_method": "dart"}, "gamma_method must be one of ['al', 'al_grace5'"),
        ({"experiment": "table2", "methods": ["al", "pl"]}, "got ['al', 'pl']: PL"),
    ],
)
def test_bad_experiment_settings_name_the_field(overrides, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        ExperimentConfig(**overrides)


def test_explicit_experiment_seeds_replace_the_seed_range():
    assert ExperimentConfig(first_seed=2, n_seeds=3).experiment_seeds() == [2, 3, 4]
    assert ExperimentConfig(first_seed=2, n_seeds=3, seeds=[11, 16]).experiment_seeds() == [11, 16]


CLI_ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
EXPERIMENT = str(Path(sys.executable).with_name("safari-experiment"))


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [EXPERIMENT, *args], cwd=REPO, env=CLI_ENV, capture_output=True, text=True, timeout=900
    )


def quick_table1(out: Path, work: Path, methods: str) -> tuple[str, ...]:
    """safari-experiment's arguments for a quick Table I of `methods` (e.g. "[pl,zero]") in out, working in work."""
    return (
        "--config_path=configs/table1_pick_place.yaml", "--quick=true", f"--methods={methods}",
        f"--output_dir={out}", f"--work_dir={work}",
    )  # fmt: skip


def test_a_seed_killed_mid_way_goes_on_from_its_partial_file_without_its_work_folder(tmp_path):
    # A session's end mid-seed on one machine, the next invocation on a fresh checkout: only the partial file
    # (committed beside the results) travels, the work folder (demos, checkpoints) does not.
    out, work = tmp_path / "out", tmp_path / "work"
    args = quick_table1(out, work, "[pl,zero]")
    partial = out / "partial" / "seed_000.json"

    def killed_once_the_partial_file_is_written() -> dict:
        proc = subprocess.Popen(
            [EXPERIMENT, *args], cwd=REPO, env=CLI_ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            start_new_session=True,
        )  # fmt: skip
        deadline = time.monotonic() + 600
        while not partial.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)
        stderr = proc.communicate()[1].decode()
        assert partial.exists(), stderr[-3000:]
        return json.loads(partial.read_text())

    first = killed_once_the_partial_file_is_written()
    assert set(first["methods"]) == {"pl"} and not (out / "seed_000.json").exists()
    # A run finished in the work folder but missing from the partial file (written before partial files were,
    # or the file lost) joins it before the next run starts, so it too survives the work folder.
    partial.unlink()
    second = killed_once_the_partial_file_is_written()
    assert second["methods"] == first["methods"]
    shutil.rmtree(work)
    again = run_cli(*args)
    assert again.returncode == 0, again.stderr[-3000:]
    seed = json.loads((out / "seed_000.json").read_text())
    assert set(seed["methods"]) == {"pl", "zero"}
    assert seed["methods"]["pl"] == first["methods"]["pl"]  # kept (its timings too), not run again
    assert seed["wall_s"] > second["wall_s"] and not (out / "partial").exists()
    table = (out / "results.md").read_text()
    assert table.count("| pl |") == 1 and table.count("| zero |") == 1


def test_safari_experiment_quick_table1_from_the_config_file_and_resume(tmp_path):
    out, work = tmp_path / "out", tmp_path / "work"
    args = quick_table1(out, work, "[pl,zero,al]")
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr[-3000:]
    seed = json.loads((out / "seed_000.json").read_text())
    methods = seed["methods"]
    assert set(methods) == {"pl", "zero", "al"}
    # Equal demo count per method, tested on the seed's own starts, and every result traceable.
    assert {m["demos"] for m in methods.values()} == {5}
    assert all(m["n_test"] == 4 and len(m["test_successes"]) == 4 for m in methods.values())
    assert seed["test_seeds"] == [1000, 1003]
    assert methods["zero"]["query_steps"] == [0, 0]  # ZERO asks at step 0 of every active episode
    assert methods["al"]["expert_frames_spent"] >= methods["al"]["expert_frames"]
    assert "safari-experiment --config_path=configs/table1_pick_place.yaml" in seed["command"]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["al_vs"]) == {"pl", "zero"}
    assert (out / "results.md").read_text().count("| al |") == 1 and (out / "fig5c.png").stat().st_size > 0
    # Resumable: a second run finds the seed done and runs nothing.
    before = (out / "seed_000.json").stat().st_mtime_ns
    again = run_cli(*args)
    assert again.returncode == 0 and (out / "seed_000.json").stat().st_mtime_ns == before
    # A finished table is not remade under settings its results were not made with: one clear error.
    table = (out / "results.md").read_text()
    other = run_cli(*args, "--policy.imagination_horizon=3")
    assert other.returncode != 0 and "Traceback" not in other.stderr
    # The first run of the seed (in the config's order) that the new settings do not reproduce is named.
    assert "holds a result of 'pl' made with other settings (policy)" in other.stderr
    assert (out / "results.md").read_text() == table
    # Methods added later run alone and join the seed's file.
    more = run_cli(*args[:2], "--methods=[pl,zero,al,random,pl_retrain]", *args[3:])
    assert more.returncode == 0, more.stderr[-3000:]
    seed2 = json.loads((out / "seed_000.json").read_text())
    assert set(seed2["methods"]) == {"pl", "zero", "al", "random", "pl_retrain"}
    assert seed2["methods"]["pl"] == methods["pl"]
    # The noise-floor control trains on exactly pl's demos; the summary pairs it with pl.
    retrain = seed2["methods"]["pl_retrain"]
    pl = methods["pl"]
    assert (retrain["demos"], retrain["expert_frames"]) == (pl["demos"], pl["expert_frames"])
    floor = json.loads((out / "summary.json").read_text())["noise_floor"]
    assert floor["n"] == 1 and floor["mean_diff"] == pytest.approx(100 * (retrain["success"] - pl["success"]))
    assert "Noise floor: pl_retrain" in (out / "results.md").read_text()
    # AL is also paired with the mean of pl's two trainings.
    al, both = (
        seed2["methods"]["al"],
        json.loads((out / "summary.json").read_text())["al_vs"]["pl, both trainings"],
    )
    assert both["mean_diff"] == pytest.approx(
        100 * (al["success"] - (pl["success"] + retrain["success"]) / 2)
    )


def test_only_the_noise_floor_control_changes_the_final_training_seed():
    seeds = {m: final_train_seed(3, m) for m in METHODS}
    assert seeds["pl_retrain"] != seeds["pl"]
    assert {s for m, s in seeds.items() if m != "pl_retrain"} == {final_train_seed(3, "pl")}
    assert final_train_seed(4, "pl") != final_train_seed(3, "pl")


def test_safari_experiment_bad_method_is_one_clear_line(tmp_path):
    proc = run_cli("--quick=true", "--methods=[pl,nope]", f"--output_dir={tmp_path}")
    assert proc.returncode != 0
    assert "methods ['nope'] are unknown" in proc.stderr and "Traceback" not in proc.stderr


def test_safari_experiment_quick_fig5a(tmp_path):
    out = tmp_path / "out"
    proc = run_cli(
        "--config_path=configs/fig5a_pick_place.yaml", "--quick=true", f"--output_dir={out}",
        f"--work_dir={tmp_path / 'work'}",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    methods = json.loads((out / "seed_000.json").read_text())["methods"]
    assert set(methods) == {"gamma_0", "gamma_0.4"}
    assert methods["gamma_0"]["method"] == "pl" and methods["gamma_0.4"]["initial_demos"] == 3
    assert (
        methods["gamma_0.4"]["demos"] == methods["gamma_0"]["demos"] == 5
        and methods["gamma_0.4"]["gamma"] == 0.4
    )
    assert (out / "fig5a.png").stat().st_size > 0


def test_safari_experiment_quick_table2_runs_each_method_at_each_gamma(tmp_path):
    out = tmp_path / "out"
    proc = run_cli(
        "--config_path=configs/table2_full_push_vision.yaml", "--quick=true", "--methods=[al_restart,dart]",
        f"--output_dir={out}", f"--work_dir={tmp_path / 'work'}",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    methods = json.loads((out / "seed_012.json").read_text())["methods"]  # the config's first seed
    assert set(methods) == {"gamma_0", "al_restart_gamma_0.4", "dart_gamma_0.4"}
    assert (
        methods["dart_gamma_0.4"]["method"] == "dart"
        and methods["al_restart_gamma_0.4"]["initial_demos"] == 3
    )
    assert all(m["demos"] == 5 for m in methods.values())
    assert (
        "| al_restart_gamma_0.4 − dart_gamma_0.4 |" not in (out / "results.md").read_text()
    )  # 1 seed: no pairs
    assert "| dart | " in (out / "results.md").read_text() and (out / "table2.png").stat().st_size > 0


def test_an_interrupted_active_run_continues_where_it_stopped(tmp_path):
    """A session's end kills a long active phase; the next invocation continues it (same demos, checkpoints and
    log) instead of starting the method over, and its result counts the episodes from before the kill."""
    out, work = tmp_path / "out", tmp_path / "work"
    args = quick_table1(out, work, "[al]")
    proc = subprocess.Popen(
        [EXPERIMENT, *args], cwd=REPO, env=CLI_ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline, logged = time.time() + 600, []
    while not logged and time.time() < deadline and proc.poll() is None:
        logs = sorted(work.glob("*/seed_000/al/active/episodes.jsonl"))
        logged = [line for line in logs[0].read_text().splitlines() if line.strip()] if logs else []
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert logged, "the active phase never logged an episode"
    assert not (out / "seed_000.json").exists()  # killed inside the active phase

    done = run_cli(*args)
    assert done.returncode == 0, done.stderr[-3000:]
    al = json.loads((out / "seed_000.json").read_text())["methods"]["al"]
    assert al["resumed"] is True and al["demos"] == 5
    assert al["tries"] >= len(logged) + 1  # the episodes before the kill count, and more ran after it
    # Every episode's query is in the result, those before the kill included.
    assert len(al["query_steps"]) == al["tries"] - al["no_query"]
    assert al["failed_takeovers"] == len(al["query_steps"]) - 2  # every other query became one of the 2 demos


def test_a_failing_seed_is_named_and_the_others_still_run(tmp_path):
    from lerobot_safari.experiments.demos import run_experiment

    cfg = ExperimentConfig(
        quick=True, methods=["pl"], output_dir=tmp_path / "out", work_dir=tmp_path / "work"
    )
    cfg.n_seeds = 2
    # Seed 0 holds a stored result made with other settings: it refuses to mix them, seed 1 still runs.
    work = cfg.work_dir / str(cfg.results_dir).strip("/").replace("/", "_") / "seed_000"
    work.mkdir(parents=True)
    (work / "pl.json").write_text(json.dumps({"method": "pl", "settings": {"n_demos": 99}}))
    with pytest.raises(RuntimeError, match=r"experiment seeds failed: \{0: .ValueError: .*other settings"):
        run_experiment(cfg, made_by="test")
    assert (tmp_path / "out" / "seed_001.json").exists() and not (tmp_path / "out" / "seed_000.json").exists()


def run_result(solved: int) -> dict:
    """A stored run's result as the report reads it: `solved` of 10 test starts."""
    timings = dict.fromkeys(("record_s", "gate_train_s", "active_episodes_s", "final_train_s", "test_s"), 1.0)
    return {"solved": solved, "success": solved / 10, "expert_frames": 100, "tries": 10, "timings": timings}


def test_table2_summary_pairs_each_gate_with_each_control_and_pl_at_the_same_gamma():
    from lerobot_safari.experiments.demos import markdown, summarize

    cfg = ExperimentConfig(
        experiment="table2", n_demos=20, n_heldout=1, gammas=[0.0, 0.5], methods=["al", "zero"], n_test=10
    )
    run = run_result
    solved = [(3, 5, 4), (4, 4, 6), (6, 5, 5), (2, 6, 3)]  # (pl, al, zero) per seed
    seeds = [
        {"methods": {"gamma_0": run(p), "al_gamma_0.5": run(a), "zero_gamma_0.5": run(z)}, "wall_s": 1.0}
        for p, a, z in solved
    ]
    summary = summarize(cfg, seeds)
    assert set(summary["gate_vs"]) == {"al_gamma_0.5 − zero_gamma_0.5", "al_gamma_0.5 − gamma_0"}
    vs_zero = summary["gate_vs"]["al_gamma_0.5 − zero_gamma_0.5"]
    assert vs_zero["wins_pct"] == 50.0 and vs_zero["losses_pct"] == 25.0  # ties count for neither
    assert vs_zero["mean_diff"] == pytest.approx(5.0)  # (+10 - 20 + 0 + 30) / 4 points
    text = markdown(cfg, summary, seeds)
    assert "| al_gamma_0.5 − gamma_0 | 50 % | 25 % | +12.5" in text
    # PL's N passive demos in every column; each method's gamma = 0 cell is PL's
    assert "| pl | 37.5 (" in text and text.count("| 37.5 (") == 4


def test_fig5a_summary_pairs_each_gamma_with_all_passive():
    from lerobot_safari.experiments.demos import markdown, summarize

    cfg = ExperimentConfig(experiment="fig5a", n_demos=20, n_heldout=1, gammas=[0.0, 0.5], n_test=10)
    run = run_result

    seeds = [
        {"methods": {"gamma_0": run(a), "gamma_0.5": run(b)}, "wall_s": 1.0}
        for a, b in [(3, 5), (4, 4), (6, 5), (2, 6)]
    ]
    vs = summarize(cfg, seeds)["vs_gamma_0"]
    assert set(vs) == {"gamma_0.5"}
    assert (
        vs["gamma_0.5"]["wins_pct"] == 50.0 and vs["gamma_0.5"]["losses_pct"] == 25.0
    )  # ties count for neither
    assert vs["gamma_0.5"]["mean_diff"] == pytest.approx(12.5)  # (+20 + 0 - 10 + 40) / 4 points
    assert "| gamma_0.5 | 50 % | 25 % | +12.5" in markdown(cfg, summarize(cfg, seeds), seeds)


def test_compare_experiments_pairs_runs_by_seed_and_refuses_other_test_starts(tmp_path):
    from lerobot_safari.experiments.demos import compare_experiments

    def write(folder, k, solved, test_seeds=(1000, 1024)):
        folder.mkdir(exist_ok=True)
        methods = {name: {"solved": n, "success": n / 25} for name, n in solved.items()}
        (folder / f"seed_{k:03d}.json").write_text(
            json.dumps({"test_seeds": list(test_seeds), "methods": methods})
        )

    a, b = tmp_path / "a", tmp_path / "b"
    for k, (x, y) in enumerate([(19, 15), (16, 11), (12, 12)]):
        write(a, k, {"gamma_0": 10, "gamma_0.8": x})
        write(b, k, {"gamma_0": 10, "gamma_0.8": y})
    write(a, 3, {"gamma_0.8": 20})  # a seed only A has: not paired
    c = compare_experiments(a, b)["gamma_0.8"]
    assert c["seeds"] == ["seed_000.json", "seed_001.json", "seed_002.json"]
    assert c["wins_pct"] == pytest.approx(200 / 3) and c["ties"] == 1
    assert c["mean_diff"] == pytest.approx(100 * (4 + 5 + 0) / 25 / 3)
    # Runs of different names: A's gamma_0.8 against B's gamma_0 (10 solved in every seed).
    c = compare_experiments(a, b, [("gamma_0.8", "gamma_0")])["gamma_0.8 vs gamma_0"]
    assert c["solved_b"] == [10, 10, 10] and c["wins_pct"] == 100.0
    with pytest.raises(ValueError, match="no seed of .* has run 'bogus'"):
        compare_experiments(a, b, [("bogus", "gamma_0")])
    write(b, 2, {"gamma_0.8": 12}, test_seeds=(2000, 2024))
    with pytest.raises(ValueError, match="seed_002.json: test starts"):
        compare_experiments(a, b)


def test_tuning_choice_takes_the_best_mean_the_nearer_candidate_within_the_margin_and_only_complete_ones(
    tmp_path,
):
    from lerobot_safari.experiments.demos import tuning_choice

    def candidate(name, per_seed):
        folder = tmp_path / name
        folder.mkdir()
        for k, runs in per_seed.items():
            methods = {r: {"success": s / 100} for r, s in runs.items()}
            (folder / f"seed_{k:03d}.json").write_text(json.dumps({"seed": k, "methods": methods}))
        return folder

    near = candidate("near", {12: {"a": 40, "b": 50, "c": 0}, 13: {"a": 60, "b": 50, "c": 0}})  # mean 50
    far = candidate("far", {12: {"a": 50, "b": 52, "c": 90}, 13: {"a": 52, "b": 50, "c": 90}})  # mean 51
    best = candidate("best", {12: {"a": 80, "b": 80}, 13: {"a": 80}})  # one seed lacks run b: not chosen
    c = tuning_choice([near, far, best], ["a", "b"], n_seeds=2, margin=2)
    assert c["chosen"] == "near" and c["rule_means"] == {
        "near": pytest.approx(50),
        "far": pytest.approx(51),
        "best": None,
    }
    assert tuning_choice([near, far], ["a", "b"], n_seeds=2, margin=0.5)["chosen"] == "far"
    assert tuning_choice([near, far], ["a", "b"], n_seeds=3, margin=2)["chosen"] is None  # two seeds of three
    assert c["seeds"]["far"][13] == pytest.approx({"a": 52, "b": 50, "c": 90})


def test_a_gate_that_never_asks_is_kept_marked_incomplete_and_its_seed_excluded(tmp_path):
    from lerobot_safari.experiments.demos import run_experiment

    cfg = ExperimentConfig(
        quick=True, methods=["pl", "al"], output_dir=tmp_path / "out", work_dir=tmp_path / "work"
    )
    cfg.policy.u_thr = 1e12  # the gate never fires: no robot-requested demo in 20 x 2 tries
    with pytest.raises(
        RuntimeError, match=r"no complete experiment seed .*al: only 0 of 2 demos after 40 tries"
    ):
        run_experiment(cfg, made_by="test")
    al = json.loads((tmp_path / "out" / "seed_000.json").read_text())["methods"]["al"]
    assert al["incomplete"] == "al: only 0 of 2 demos after 40 tries" and al["demos"] == 3
    assert al["n_test"] == cfg.n_test and al["no_query"] == 40


def recorded_experiments() -> list[tuple[Path, str]]:
    """Every results folder under docs/results that `safari-experiment` made from a demonstrations experiment
    config (Table I, Fig. 5A), with the command it records (other studies check their own: test_judge.py)."""
    from lerobot_safari.experiments.studies import study_of

    found = []
    for md in sorted((REPO / "docs" / "results").rglob("results.md")):
        made_by = [
            line for line in md.read_text().splitlines() if line.startswith("Made by: `safari-experiment ")
        ]
        if not made_by:
            continue
        command = made_by[-1].removeprefix("Made by: `").removesuffix("`")
        config = next(
            (a.split("=", 1)[1] for a in shlex.split(command) if a.startswith("--config_path=")), None
        )
        # no config: Table I's defaults
        if config is None or study_of(REPO / config) in ("table1", "fig5a", "table2"):
            found.append((md.parent, command))
    return found


EXPERIMENTS_ON_DISK = recorded_experiments()


@pytest.mark.parametrize(
    ("folder", "made_by"),
    EXPERIMENTS_ON_DISK,
    ids=[str(f.relative_to(REPO / "docs")) for f, _ in EXPERIMENTS_ON_DISK],
)
def test_every_stored_result_is_reproduced_by_the_command_it_records(folder, made_by, monkeypatch):
    # Rerunning the recorded command must reuse every stored seed (what "resumable" and "one command per
    # experiment" promise): a config whose defaults drifted from its results would refuse them instead.
    import draccus

    monkeypatch.chdir(REPO)
    args = shlex.split(made_by)[1:]
    config_path = next((a.split("=", 1)[1] for a in args if a.startswith("--config_path=")), None)
    args = [a for a in args if not a.startswith("--config_path=")]
    cfg = draccus.parse(
        ExperimentConfig, config_path, args=[a for a in args if not a.startswith("--config_path=")]
    )
    assert cfg.results_dir.resolve() == folder.resolve()
    wanted = {name for name, _, _ in seed_runs(cfg)}
    seeds = sorted(folder.glob("seed_*.json"))
    assert seeds
    for path in seeds:
        for name, result in json.loads(path.read_text())["methods"].items():
            if name in wanted:
                check_reusable(result, cfg, name, path)


def test_an_abandoned_attempt_is_reported_beside_the_table_run_by_run(tmp_path):
    from lerobot_safari.experiments.demos import markdown, summarize

    earlier = tmp_path / "first_attempt"
    earlier.mkdir()
    policy = {"u_thr": 1.5}
    gate = {
        "settings": {"method": ["active", {"gate": "uncertainty"}], "policy": policy},
        "failed_takeovers": 7,
    }
    passive = {"method": ["passive", {}], "policy": policy}
    pl = {**run_result(3), "settings": passive, "method": "pl", "n_test": 10, "tries": 0}
    al = {**run_result(4), **gate, "method": "al", "n_test": 10, "tries": 30}
    zero_settings = {"method": ["active", {"gate": "zero"}], "policy": policy}  # asks; uses no u_thr
    zero = {**al, **run_result(5), "settings": zero_settings, "method": "zero", "failed_takeovers": 0}
    # A method the code no longer names: its stored settings say which gate it ran with.
    renamed = {**al, "method": "al_since_renamed"}
    (earlier / "seed_000.json").write_text(
        json.dumps(
            {
                "seed": 0,
                "methods": {"gamma_0": pl, "al_gamma_0.5": al, "zero_gamma_0.5": zero, "old_0.5": renamed},
            }
        )
    )
    (earlier / "seed_001_al_gamma_0.5.json").write_text(json.dumps({**al, "solved": 2, "tries": 12}))
    kwargs = {"experiment": "table2", "n_demos": 20, "n_heldout": 1, "gammas": [0.0, 0.5], "methods": ["al"]}
    kwargs["n_test"] = 10
    with pytest.raises(ValueError, match=r"abandoned: \['.*empty'\] hold no seed_\*\.json"):
        ExperimentConfig(**kwargs, abandoned=[tmp_path / "empty"])
    cfg = ExperimentConfig(**kwargs, abandoned=[earlier], output_dir=tmp_path / "table")
    seeds = [{"methods": {"gamma_0": run_result(5), "al_gamma_0.5": run_result(6)}, "wall_s": 1.0}] * 2
    text = markdown(cfg, summarize(cfg, seeds), seeds)
    rows = [x for x in text.splitlines() if x.startswith("| [first_attempt](../first_attempt/)")]
    assert rows == [
        "| [first_attempt](../first_attempt/) | 0 | gamma_0 | pl | – | 3 / 10 | 0 | – |",
        "| [first_attempt](../first_attempt/) | 0 | al_gamma_0.5 | al | 1.5 | 4 / 10 | 30 | 7 |",
        "| [first_attempt](../first_attempt/) | 0 | zero_gamma_0.5 | zero | – | 5 / 10 | 10 | 0 |",
        "| [first_attempt](../first_attempt/) | 0 | old_0.5 | al_since_renamed | 1.5 | 4 / 10 | 30 | 7 |",
        "| [first_attempt](../first_attempt/) | 1 | al_gamma_0.5 | al | 1.5 | 2 / 10 | 12 | 7 |",
    ]
    assert "| pl | 50.0 (" in text  # the table itself holds this experiment's seeds alone
