"""Robot-gated DAgger for a LeRobot ACT on the real pick-place sim: every arm spends the same expert-frame
budget, the judge's and the random takeovers keep policy frames and corrections with `intervention`, the actor
is fine-tuned from its checkpoint, and the study resumes without simulating again."""

import dataclasses
import json

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.experiments.judge.dagger import ARMS, DaggerStudyConfig, run_dagger_study
from lerobot_safari.modeling_safari_guard import load_part
from lerobot_safari.record.active import ActiveConfig
from lerobot_safari.record.features import INTERVENTION

TINY_ACT = {"dim_model": 32, "dim_feedforward": 64, "n_heads": 2, "n_encoder_layers": 1, "n_decoder_layers": 1,
            "n_vae_encoder_layers": 1, "chunk_size": 10, "n_action_steps": 1, "use_vae": False,
            "normalization_mapping": {"STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}}  # fmt: skip
BUDGET = 40


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("dagger")
    cfg = DaggerStudyConfig(
        env=SafariFetchPickPlaceEnv(perturb_steps=10, obs_layout="split"), actor_fields=TINY_ACT,
        actor_steps=30, finetune_steps=20, judge_steps=100, n_demos=3, n_heldout=1, expert_frames=BUDGET,
        max_tries=30, n_seeds=1, n_test=4, n_validation=4, tune=True, workers=1, output_dir=root / "out",
        work_dir=root / "work", gate_threshold="validation",
    )  # fmt: skip
    return cfg, run_dagger_study(cfg)


def test_every_arm_spends_the_same_expert_frame_budget(study):
    cfg, summary = study
    seed = json.loads((cfg.output_dir / "seed0.json").read_text())
    assert set(seed["arms"]) == set(ARMS)
    episode_length = cfg.env.episode_length
    for arm, run in seed["arms"].items():
        if ARMS[arm][0] is None:
            assert run["expert_frames"] == 0 and run["trained_episodes"] == cfg.n_demos
            continue
        # stopped by the budget (not the try limit), overrunning it by at most one episode
        assert not run["incomplete"], arm
        assert BUDGET <= run["expert_frames"] < BUDGET + episode_length, arm
        assert run["trained_episodes"] == cfg.n_demos + run["demos_added"], arm
    # ZERO and PL: the expert from step 0 of every episode; the random gate: a takeover in every episode
    assert all(s == 0 for s in seed["arms"]["zero"]["query_steps"])
    assert seed["arms"]["random"]["takeovers"] == seed["arms"]["random"]["tries"]
    assert set(summary["arms"]) == set(ARMS) and set(summary["paired"]) == {
        f"judge - {a}" for a in ARMS if a != "judge"
    }
    for name in ("results.md", "results.json", "dagger.png"):
        assert (cfg.output_dir / name).stat().st_size > 0


def test_takeover_episodes_keep_policy_frames_and_corrections_with_intervention(study):
    cfg, _ = study
    seed = json.loads((cfg.output_dir / "seed0.json").read_text())
    for arm in ("judge", "random"):
        active = cfg.seed_work(0) / "arms" / arm / "active" / "rollouts"
        data = LeRobotDataset("local/safari_dagger_rollouts", root=active).hf_dataset.with_format("numpy")
        flags = np.asarray(data[INTERVENTION]).reshape(-1).astype(bool)
        episodes = np.asarray(data["episode_index"])
        assert len(np.unique(episodes)) == seed["arms"][arm]["tries"]
        assert flags.sum() == seed["arms"][arm]["expert_frames"]
        for e in np.unique(episodes):  # policy frames, then (after a takeover) only the expert's
            f = flags[episodes == e]
            assert not np.any(f[:-1] & ~f[1:]), f"{arm} episode {e}: the expert handed back"
    random_steps = seed["arms"]["random"]["query_steps"]
    assert any(step > 0 for step in random_steps), "random takeovers should let the actor act first"
    demos = LeRobotDataset("local/safari_dagger", root=cfg.seed_work(0) / "arms" / "judge" / "demos")
    assert demos.num_episodes == cfg.n_demos + cfg.n_heldout + seed["arms"]["judge"]["demos_added"]


def test_the_actor_is_fine_tuned_from_its_checkpoint(study):
    cfg, _ = study
    work = cfg.seed_work(0)
    base = load_part(work / "actor")[0].state_dict()
    tuned_policy = load_part(work / "arms" / "pl" / "actor")[0]
    assert tuned_policy.config.type == "act"
    tuned = tuned_policy.state_dict()
    moved = sum(float((tuned[k] - base[k]).abs().sum()) for k in base if base[k].is_floating_point())
    assert moved > 0, "fine-tuning changed nothing"
    # 20 steps from the checkpoint stay near it (a fresh initialization would be about `scale` away)
    scale = sum(float(base[k].abs().sum()) for k in base if base[k].is_floating_point())
    assert moved < 0.2 * scale


def test_a_rerun_resumes_without_simulating(study):
    cfg, summary = study
    before = (cfg.output_dir / "seed0.json").stat().st_mtime_ns
    again = run_dagger_study(cfg)
    assert (cfg.output_dir / "seed0.json").stat().st_mtime_ns == before
    assert json.dumps(again["arms"]) == json.dumps(summary["arms"])  # NaN-aware (one seed: no interval)


def test_the_judge_arm_records_its_threshold_and_reruns_alone_under_the_other_rule(study):
    cfg, _ = study
    arms = cfg.seed_work(0) / "arms"
    first = json.loads((cfg.output_dir / "seed0.json").read_text())["arms"]
    validation = json.loads((cfg.seed_work(0) / "validation.json").read_text())
    assert validation["episodes"] == cfg.n_validation
    judge = first["judge"]
    assert judge["gate_threshold"] == "validation"
    if np.isfinite(validation["threshold"]):
        assert (
            judge["query_threshold_from"] == "validation"
            and judge["query_threshold"] == validation["threshold"]
        )
    else:  # too few successful validation episodes for a conformal level: the judge's own threshold
        assert judge["query_threshold_from"].startswith("heldout")
    others = {a: (arms / f"{a}.json").stat().st_mtime_ns for a in ARMS if a != "judge"}
    heldout = dataclasses.replace(cfg, gate_threshold="heldout")
    again = json.loads(json.dumps(run_dagger_study(heldout)))
    rerun = json.loads((cfg.output_dir / "seed0.json").read_text())["arms"]
    assert (
        rerun["judge"]["gate_threshold"] == "heldout" and rerun["judge"]["query_threshold_from"] == "heldout"
    )
    base = json.loads((cfg.seed_work(0) / "base.json").read_text())
    assert rerun["judge"]["query_threshold"] == base["query_threshold"]
    assert {a: (arms / f"{a}.json").stat().st_mtime_ns for a in others} == others  # only the judge arm reran
    assert all(rerun[a] == first[a] for a in others) and set(again["arms"]) == set(ARMS)
    frames = dataclasses.replace(cfg, gate_threshold="validation_frames")
    run_dagger_study(frames)
    judge = json.loads((cfg.output_dir / "seed0.json").read_text())["arms"]["judge"]
    assert judge["gate_threshold"] == "validation_frames"
    if np.isfinite(validation["frames_threshold"]):
        assert judge["query_threshold_from"] == "validation_frames"
        assert judge["query_threshold"] == validation["frames_threshold"]
    else:  # the actor solved no validation episode: the judge's own threshold
        assert judge["query_threshold"] == base["query_threshold"]


def test_a_lost_work_folder_is_remade_exactly_and_the_judge_arm_reruns_alone(study, tmp_path):
    from lerobot_safari.experiments.judge.dagger import same_actor

    cfg, _ = study
    stored = json.loads((cfg.output_dir / "seed0.json").read_text())
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "seed0.json").write_text(json.dumps(stored))
    rule = "validation" if stored["arms"]["judge"]["gate_threshold"] != "validation" else "validation_frames"
    moved = dataclasses.replace(
        cfg, gate_threshold=rule, output_dir=tmp_path / "out", work_dir=tmp_path / "work"
    )
    run_dagger_study(moved)  # a fresh checkout: the results are stored, the work folder (actor, judge) is not
    remade = json.loads((moved.seed_work(0) / "base.json").read_text())
    assert same_actor(stored["base"], remade)  # seeded one-thread training reproduces the actor and judge
    again = json.loads((tmp_path / "out" / "seed0.json").read_text())
    assert again["base"] == stored["base"]
    assert all(again["arms"][a] == stored["arms"][a] for a in ARMS if a != "judge")
    assert again["arms"]["judge"]["gate_threshold"] == rule
    remade_arms = {p.name for p in (moved.seed_work(0) / "arms").iterdir()}
    assert remade_arms == {"judge", "judge.json"}  # the stored arms are not simulated again
    assert not same_actor(stored["base"], remade | {"actor_final_loss": remade["actor_final_loss"] + 1e-9})


def test_the_per_step_rule_asks_above_the_u_typical_at_that_step_of_the_actors_successes(study):
    from lerobot_safari.experiments.judge.dagger import validation_step_reference
    from lerobot_safari.record.features import UNCERTAINTY

    cfg, _ = study
    work = cfg.seed_work(0)
    judges_own = json.loads((work / "base.json").read_text())["query_threshold"]
    # The actor's successful validation rollouts, as stored for the rule: u far above anything the judge meets
    # over their first 10 steps, far below after (a tiny actor trained 30 steps solves none by itself).
    validation = json.loads((work / "validation.json").read_text())
    validation["solved_u"] = [[1e12] * 10 + [1e-9] * 30, [1e12] * 10 + [1e-9] * 20]
    (work / "validation.json").write_text(json.dumps(validation))
    steps_cfg = dataclasses.replace(cfg, gate_threshold="validation_steps", step_window=2)
    run_dagger_study(steps_cfg)
    judge = json.loads((cfg.output_dir / "seed0.json").read_text())["arms"]["judge"]
    reference = validation_step_reference(validation["solved_u"], 2, cfg.judge.heldout_quantile)
    assert judge["gate_threshold"] == judge["query_threshold_from"] == "validation_steps"
    assert judge["step_reference"] == reference and judge["query_threshold"] == judges_own
    thresholds = np.maximum(judges_own, cfg.judge.u_thr * np.asarray(reference))
    assert thresholds[:8].min() > 1e9 and thresholds[-1] == judges_own
    rollouts = cfg.seed_work(0) / "arms" / "judge" / "active" / "rollouts"
    data = LeRobotDataset("local/safari_dagger_rollouts", root=rollouts).hf_dataset.with_format("numpy")
    flags = np.asarray(data[INTERVENTION]).reshape(-1).astype(bool)
    u, episodes = np.asarray(data[UNCERTAINTY]).reshape(-1), np.asarray(data["episode_index"])
    asked = 0
    # the actor acts while u <= the threshold of its step; the first u above asks
    for e in np.unique(episodes):
        f, ue = flags[episodes == e], u[episodes == e]
        acted = int(np.argmax(f)) if f.any() else len(f)
        at = thresholds[np.minimum(np.arange(len(f)), len(thresholds) - 1)]
        assert np.all(ue[:acted] <= at[:acted]), f"episode {e}: u crossed its step's threshold without asking"
        if f.any():
            assert ue[acted] > at[acted], f"episode {e}: asked below its step's threshold"
            asked += 1
    # it asked, and never over the first steps, where the successes' u is typical
    assert asked == judge["takeovers"] > 0 and all(step >= 8 for step in judge["query_steps"])


def test_the_frames_threshold_is_the_judges_rule_over_every_frame_of_the_actors_successes():
    from lerobot_safari.calibration import frames_threshold

    traces = [np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0])]
    assert frames_threshold(traces, 1.5, 0.5) == pytest.approx(1.5 * 3.0)
    assert frames_threshold(traces, 2.0, 1.0) == pytest.approx(10.0)  # one odd frame sets only q = 1
    assert frames_threshold([], 1.5, 0.9) == float("inf")


def test_two_tasks_never_share_a_seeds_work_folder(tmp_path):
    from lerobot_safari.envs.configs import SafariFetchStackEnv

    pick = DaggerStudyConfig(output_dir=tmp_path)
    stack = DaggerStudyConfig(env=SafariFetchStackEnv(obs_layout="split"), output_dir=tmp_path)
    assert pick.seed_work(0) != stack.seed_work(0) and pick.seed_work(0).parent.name == pick.env.type


def test_bad_settings_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="active.expert_frames must be >= 0"):
        ActiveConfig(expert_frames=-1)
    with pytest.raises(ValueError, match="active.query_threshold must be a finite number > 0"):
        ActiveConfig(query_threshold=0.0)
    with pytest.raises(ValueError, match="gate_threshold must be one of"):
        DaggerStudyConfig(gate_threshold="conformal", output_dir=tmp_path)
    with pytest.raises(ValueError, match="step_window must be >= 1"):
        DaggerStudyConfig(gate_threshold="validation_steps", step_window=0, output_dir=tmp_path)
    with pytest.raises(ValueError, match=r"arms must be a non-empty subset"):
        DaggerStudyConfig(arms=["judge", "dagger"], output_dir=tmp_path)
    with pytest.raises(ValueError, match="env.obs_layout=split"):
        DaggerStudyConfig(env=SafariFetchPickPlaceEnv(), output_dir=tmp_path)
