"""The active record loop: the robot asks, the expert takes over from the current state, demos are saved."""

import copy
import dataclasses
import json
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from lerobot_safari.envs.factory import make_env
from lerobot_safari.record.active import STATE_FILE, ActiveConfig, BCHeadActor, SafariBundle, run_sim_active
from lerobot_safari.record.durable import EPISODE_SEED, DurableRecorder, committed_episodes
from lerobot_safari.record.gates import RandomGate
from lerobot_safari.record.loop import INTERVENTION, UNCERTAINTY, Judge, run_episode, sim_devices
from tests.conftest import REPO_ID
from tests.test_cli import BIN, ENV, run


def test_expert_takes_over_from_the_state_the_policy_left(trained):
    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    devices = sim_devices(env_cfg, "t")
    expert = make_expert(env_cfg.type)
    seen_query_steps = set()
    for seed in (21, 22, 23):
        record = run_episode(devices, RandomGate(), seed, BCHeadActor(policy, pre, post), Judge(policy, pre))
        acted = np.array([bool(f[INTERVENTION][0]) for f in record.frames])
        if record.query is None:
            assert not acted.any()
            continue
        seen_query_steps.add(record.query.step)
        # Policy frames first, then the takeover, never back: the expert finishes the episode.
        assert not acted[: record.query.step].any() and acted[record.query.step :].all()
        states = np.stack([f[OBS_STATE] for f in record.frames])
        actions = np.stack([f[ACTION] for f in record.frames])
        np.testing.assert_allclose(np.stack([expert(s) for s in states[acted]]), actions[acted], atol=1e-6)
        assert all(np.isfinite(f[UNCERTAINTY][0]) and f[EPISODE_SEED][0] == seed for f in record.frames)
        # Replaying the executed actions from the seed reproduces every stored state: the expert continued
        # from where the policy was, with no reset at the takeover.
        env = make_env(env_cfg)
        obs, _ = env.reset(seed=seed)
        for t in range(len(actions) - 1):
            np.testing.assert_allclose(obs["agent_pos"], states[t], atol=1e-5)
            obs, *_ = env.step(actions[t])
        env.close()
    assert len(seen_query_steps) >= 2
    devices.disconnect()


@pytest.mark.parametrize("gate", ["ensemble", "oracle", "zero"])
def test_active_phase_in_process_with_each_control_gate(trained, demo_root, tmp_path, gate):
    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    active = ActiveConfig(gate=gate, train_steps=300, ensemble_size=2, retrain_every=0, max_tries=6)
    bundle = SafariBundle(trained["policy"], trained["pre"], trained["post"])
    if gate == "ensemble":
        bundle = None  # trained by the loop itself, with its members
    config = trained["policy"].config
    summary = run_sim_active(
        config, active, env_cfg, REPO_ID, root, tmp_path / "active", 2, 300, pretrained=bundle
    )
    demos = DurableRecorder.resume(REPO_ID, root, env_cfg)
    demos.close()
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    assert len(logs) == summary.tries <= 6 and sum(e["demo_saved"] for e in logs) == summary.demos_added
    assert demos.num_episodes == 12 + summary.demos_added
    assert summary.no_query == sum(e["query_step"] is None for e in logs)
    if gate == "zero":  # full demos from the perturbed starts: every expert completion is a demo
        assert all(e["query_step"] == 0 for e in logs) and summary.demos_added == 2
    if gate == "oracle":  # the 12-demo BC policy errs by more than 0.5 somewhere in most episodes
        assert summary.demos_added == 2 and all(e["query_step"] is not None for e in logs if e["demo_saved"])
    from lerobot_safari.experiments.gate_report import gate_report

    report = gate_report(tmp_path / "active", REPO_ID)  # read back from the folder the phase left
    assert report["episodes"] == summary.tries and report["no_query"] == summary.no_query
    assert report["queries"] == summary.tries - summary.no_query
    assert report["demos_saved"] == summary.demos_added
    steps = report["query_steps_of_saved_and_failed_takeovers"]
    assert len(steps["saved"]) == summary.demos_added and len(steps["failed"]) == summary.failed_takeovers
    caught = [
        v["failed_caught"] for v in report["threshold_scale_c"].values() if v["failed_caught"] is not None
    ]
    assert caught == sorted(caught)  # a lower threshold catches at least the failures a higher one does
    if gate == "ensemble":
        folder = tmp_path / "active" / "checkpoints" / "demos_0012"
        assert len(sorted(folder.glob("ensemble_*"))) == 1
        threshold = json.loads((folder / "ensemble.json").read_text())["threshold"]
        assert np.isfinite(threshold) and threshold > 0


def test_demo_from_start_records_the_asked_instance_from_its_start(trained, demo_root, tmp_path):
    """demo_from="start": the episode stops where the robot asked, and the expert demonstrates the same task
    instance (same seed, same perturbed start) from step 0; that full demo is what the dataset gains."""
    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    active = ActiveConfig(gate="oracle", demo_from="start", train_steps=300, retrain_every=0, max_tries=6)
    bundle = SafariBundle(trained["policy"], trained["pre"], trained["post"])
    summary = run_sim_active(
        trained["policy"].config,
        active,
        env_cfg,
        REPO_ID,
        root,
        tmp_path / "active",
        2,
        300,
        pretrained=bundle,
    )
    assert summary.demos_added == 2 and summary.failed_takeovers == 0  # a demo from the start always finishes
    data = LeRobotDataset(REPO_ID, root=root).hf_dataset.with_format("numpy")
    rollouts = LeRobotDataset(f"{REPO_ID}_rollouts", root=tmp_path / "active" / "rollouts").hf_dataset
    rollouts = rollouts.with_format("numpy")
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    for episode, log in zip(range(12, 14), [e for e in logs if e["demo_saved"]], strict=True):
        demo = np.asarray(data["episode_index"]) == episode
        assert int(np.asarray(data[EPISODE_SEED])[demo][0]) == log["seed"]
        assert demo.sum() == log["expert_frames"]
        # The demo starts where the policy's episode started (same seed and perturbation), not at the query.
        asked = np.asarray(rollouts[EPISODE_SEED]).ravel() == log["seed"]
        policy_states = np.asarray(rollouts[OBS_STATE])[asked]
        np.testing.assert_allclose(np.asarray(data[OBS_STATE])[demo][0], policy_states[0], atol=1e-6)
        # The policy's episode ends at the query: its last frame is the hand-over, nothing after it.
        assert len(policy_states) == log["query_step"] + 1
        assert np.asarray(rollouts[INTERVENTION]).ravel()[asked].tolist() == [False] * log["query_step"] + [
            True
        ]


def test_pool_asks_for_the_most_uncertain_of_its_screened_instances_and_resumes(trained, demo_root, tmp_path):
    """active.pool=2 (the budgeted gate): the policy acts two instances to their end, then the expert
    demonstrates, from its start, the one with the higher mean u; a phase stopped between the screening and
    the query asks at once when resumed."""
    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    bundle = SafariBundle(trained["policy"], trained["pre"], trained["post"])

    def phase(max_tries: int, resume: bool):
        active = ActiveConfig(
            demo_from="start", pool=2, train_steps=300, retrain_every=0, max_tries=max_tries
        )
        args = (trained["policy"].config, active, env_cfg, REPO_ID, root, tmp_path / "active", 2, 300)
        return run_sim_active(*args, pretrained=bundle, resume=resume)

    first = phase(max_tries=2, resume=False)  # stops after the screening, before the query
    assert first.tries == 2 and first.demos_added == 0 and first.no_query == 2
    summary = phase(max_tries=6, resume=True)
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    assert [e["pool_of"] for e in logs] == [0, 0, 2, 0, 0, 2] and summary.tries == 6
    assert summary.demos_added == sum(e["demo_saved"] for e in logs) == 2  # a demo from the start finishes
    rollouts = LeRobotDataset(f"{REPO_ID}_rollouts", root=tmp_path / "active" / "rollouts").hf_dataset
    rollouts = rollouts.with_format("numpy")
    episode = np.asarray(rollouts["episode_index"])
    acted = np.asarray(rollouts[INTERVENTION]).ravel()
    u = np.asarray(rollouts[UNCERTAINTY]).ravel()
    data = LeRobotDataset(REPO_ID, root=root).hf_dataset.with_format("numpy")
    for i in (2, 5):
        screens, query = logs[i - 2 : i], logs[i]
        for j, log in zip((i - 2, i - 1), screens, strict=True):  # the policy acted each to its end
            assert log["query_step"] is None and not acted[episode == j].any()
            np.testing.assert_allclose(log["mean_u"], u[episode == j].mean(), rtol=1e-5)
        chosen = max(screens, key=lambda e: e["mean_u"])
        assert query["seed"] == chosen["seed"] and query["query_step"] == 0
        assert query["query_u"] == chosen["mean_u"] and acted[episode == i].all()
        # The demo is that instance from its start: the same first state as the policy's screening episode.
        demo = np.asarray(data[EPISODE_SEED]).ravel() == chosen["seed"]
        screened = episode == i - 2 + screens.index(chosen)
        np.testing.assert_allclose(
            np.asarray(data[OBS_STATE])[demo][0], np.asarray(rollouts[OBS_STATE])[screened][0], atol=1e-6
        )
    with pytest.raises(ValueError, match="active.pool=2"):
        ActiveConfig(pool=2)  # the budgeted gate demonstrates from the start: demo_from must say so


def test_prefix_relabel_saves_the_whole_episode_with_expert_labels(trained, demo_root, tmp_path):
    """prefix="relabel": the saved demo is the policy's frames before the takeover, each labelled with the
    expert's action at that state (not the policy's), then the takeover; the full episode keeps what ran."""
    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    active = ActiveConfig(gate="random", prefix="relabel", train_steps=300, retrain_every=0, max_tries=8)
    bundle = SafariBundle(trained["policy"], trained["pre"], trained["post"])
    config = trained["policy"].config
    summary = run_sim_active(
        config, active, env_cfg, REPO_ID, root, tmp_path / "active", 2, 400, pretrained=bundle
    )
    assert summary.demos_added == 2
    logs = list(map(json.loads, (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()))
    saved = [e for e in logs if e["demo_saved"]]
    assert [e["labeled_frames"] for e in saved] == [e["query_step"] for e in saved]
    assert summary.labeled_frames == sum(e["query_step"] for e in saved) > 0
    data = LeRobotDataset(REPO_ID, root=root).hf_dataset.with_format("numpy")
    rollouts = LeRobotDataset(f"{REPO_ID}_rollouts", root=tmp_path / "active" / "rollouts").hf_dataset
    rollouts = rollouts.with_format("numpy")
    expert = make_expert(env_cfg.type)
    executed, relabeled = [], []
    for episode, log in zip(range(12, 14), saved, strict=True):
        demo = np.asarray(data["episode_index"]) == episode
        ran = np.asarray(rollouts[EPISODE_SEED]).ravel() == log["seed"]
        states, actions = np.asarray(data[OBS_STATE])[demo], np.asarray(data[ACTION])[demo]
        # Every frame of the episode, in order, from its start: the demo covers the drift too.
        np.testing.assert_allclose(states, np.asarray(rollouts[OBS_STATE])[ran], atol=1e-6)
        assert demo.sum() == log["labeled_frames"] + log["expert_frames"]
        # Every label is the expert's action at that state; before the query, not what the policy did.
        np.testing.assert_allclose(actions, np.stack([expert(s) for s in states]), atol=1e-6)
        executed.append(np.asarray(rollouts[ACTION])[ran][: log["query_step"]])
        relabeled.append(actions[: log["query_step"]])
    assert not np.allclose(np.concatenate(executed), np.concatenate(relabeled), atol=1e-3)


def test_miss_decay_lowers_a_threshold_the_policy_never_reaches_until_the_gate_asks(
    trained, demo_root, tmp_path
):
    """A threshold far above every u (as a calibration on one held-out demo can give) never asks; with
    miss_decay each failed episode without a query lowers it, so the phase gets its demo instead of stalling."""
    import copy

    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    policy = copy.deepcopy(trained["policy"])
    policy.config.u_thr = 1e6
    calibrated = policy.query_threshold
    active = ActiveConfig(  # decays the judge's own threshold (no solved episode joins the reference)
        gate="uncertainty", miss_decay=0.5, solved_reference=0, train_steps=300, retrain_every=0, max_tries=40
    )
    bundle = SafariBundle(policy, trained["pre"], trained["post"])
    summary = run_sim_active(
        policy.config, active, env_cfg, REPO_ID, root, tmp_path / "active", 1, 500, pretrained=bundle
    )
    logs = list(map(json.loads, (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()))
    first = next(i for i, e in enumerate(logs) if e["query_step"] is not None)
    misses = sum(e["query_step"] is None and not e["success"] for e in logs[:first])
    assert misses >= 3  # it did not ask at the calibrated threshold
    assert logs[first]["threshold"] == pytest.approx(calibrated * 0.5**misses, rel=1e-5)
    assert summary.demos_added == 1 or summary.failed_takeovers > 0


def test_solved_reference_asks_above_the_u_of_the_policys_own_solved_episodes(trained, demo_root, tmp_path):
    """A held-out reference far above every u the policy meets (one held-out demo's new goal) never asks; with
    active.solved_reference=1, once the checkpoint has solved an episode, it asks above u_thr x the q90 of u
    over the frames it solved, as the episodes' own logs and the full-episode dataset say."""
    import torch

    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=2)
    policy = copy.deepcopy(trained["policy"])
    policy.set_calibration(torch.ones(4), torch.full((4,), 1e9))  # a judge threshold no u reaches
    config = policy.config
    active = ActiveConfig(
        gate="uncertainty", solved_reference=1, solved_reference_pool=False, train_steps=300, retrain_every=0,
        max_tries=12,
    )  # fmt: skip
    bundle = SafariBundle(policy, trained["pre"], trained["post"])
    run_sim_active(config, active, env_cfg, REPO_ID, root, tmp_path / "active", 1, 300, pretrained=bundle)
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    rollouts = LeRobotDataset(f"{REPO_ID}_rollouts", root=tmp_path / "active" / "rollouts").hf_dataset
    rollouts = rollouts.with_format("numpy")
    episode = np.asarray(rollouts["episode_index"])
    for i, log in enumerate(logs):
        solved_alone = log["success"] and log["query_step"] is None
        assert (log["solved_u"] is not None) == solved_alone
        if solved_alone:  # u of every frame, as stored with the episode
            np.testing.assert_allclose(
                log["solved_u"], np.asarray(rollouts[UNCERTAINTY])[episode == i].ravel()
            )
    first = next(i for i, log in enumerate(logs) if log["query_step"] is not None)
    before = [log["solved_u"] for log in logs[:first] if log["solved_u"]]
    assert before  # it asked only once an episode was solved: the judge's own threshold never fired
    expected = config.u_thr * np.quantile(np.concatenate(before), config.heldout_quantile)
    assert logs[first]["threshold"] == pytest.approx(expected, rel=1e-5)
    assert logs[first]["query_u"] > logs[first]["threshold"]
    with pytest.raises(ValueError, match="active.solved_reference=2 sets the threshold .* choose one"):
        ActiveConfig(solved_reference=2, step_reference_window=5)
    with pytest.raises(ValueError, match="active.solved_reference must be >= 0"):
        ActiveConfig(solved_reference=-1)


def test_the_pooled_solved_reference_is_the_uncertainty_gates_default_unless_a_threshold_is_set():
    default = ActiveConfig()
    assert (default.solved_reference, default.solved_reference_pool) == (1, True)
    assert ActiveConfig(solved_reference=0).solved_reference == 0  # the paper's held-out reference
    for other in (
        ActiveConfig(gate="random"), ActiveConfig(query_threshold=3.0, retrain_every=0),
        ActiveConfig(step_reference_window=5),
    ):  # fmt: skip
        assert other.solved_reference == 0


def test_solved_reference_pool_joins_the_solved_frames_to_the_held_out_sample(trained, demo_root, tmp_path):
    """With active.solved_reference_pool the reference sample is the held-out frames' u plus the u of every
    frame the checkpoint solved without asking (the uncertainty gate's default): each query's threshold is
    u_thr x its q90 then; the phase resumes only with its rule (a state without one: the held-out rule)."""
    from lerobot_safari.record.bundle import heldout_frame_u

    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=2)
    policy, config = trained["policy"], trained["policy"].config
    active = ActiveConfig(gate="uncertainty", train_steps=300, retrain_every=0, max_tries=12)
    bundle = SafariBundle(policy, trained["pre"], trained["post"])
    run_sim_active(config, active, env_cfg, REPO_ID, root, tmp_path / "active", 4, 300, pretrained=bundle)
    held_u, _ = heldout_frame_u(bundle, REPO_ID, root, [10, 11])
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    pooled_queries = 0
    for i, log in enumerate(logs):
        if log["query_step"] is None:
            continue
        before = [e["solved_u"] for e in logs[:i] if e["solved_u"]]
        expected = policy.query_threshold
        if before:
            pooled_queries += 1
            expected = config.u_thr * np.quantile(np.concatenate([held_u, *before]), config.heldout_quantile)
        assert log["threshold"] == pytest.approx(expected, rel=1e-5)
    assert pooled_queries  # it asked after a solved episode joined the sample
    paper = dataclasses.replace(active, solved_reference=0)
    with pytest.raises(
        ValueError, match="gated with active.solved_reference=1, active.solved_reference_pool=true"
    ):
        run_sim_active(
            config, paper, env_cfg, REPO_ID, root, tmp_path / "active", 4, 300, pretrained=bundle, resume=True
        )
    state_path = tmp_path / "active" / STATE_FILE
    state = json.loads(state_path.read_text())
    del state["solved_reference"]  # as a version before the pooled default wrote it
    state_path.write_text(json.dumps(state))
    with pytest.raises(
        ValueError, match=r"solved_reference=0, active.solved_reference_pool=false \(recorded before the rule"
    ):
        run_sim_active(
            config,
            active,
            env_cfg,
            REPO_ID,
            root,
            tmp_path / "active",
            4,
            300,
            pretrained=bundle,
            resume=True,
        )
    resumed = run_sim_active(  # the held-out rule the message names resumes it
        config, paper, env_cfg, REPO_ID, root, tmp_path / "active", 4, 300, pretrained=bundle, resume=True
    )
    assert resumed.tries == len(logs)


def test_step_reference_gate_keeps_the_held_out_u_per_step_and_asks_above_it(trained, demo_root, tmp_path):
    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    active = ActiveConfig(
        gate="uncertainty", train_steps=300, retrain_every=0, max_tries=4, step_reference_window=2
    )
    bundle = SafariBundle(trained["policy"], trained["pre"], trained["post"])
    config = trained["policy"].config
    run_sim_active(config, active, env_cfg, REPO_ID, root, tmp_path / "active", 1, 300, pretrained=bundle)
    # the held-out demos' u per step, one entry per step of the longest held-out demo
    data = LeRobotDataset(REPO_ID, root=demo_root).hf_dataset.with_format("numpy")
    heldout = np.isin(np.asarray(data["episode_index"]), [10, 11])
    reference = np.asarray(bundle.step_reference)
    assert len(reference) == np.asarray(data["frame_index"])[heldout].max() + 1 and (reference > 0).all()
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    assert any(log["query_step"] is not None for log in logs)
    for log in logs:
        if log["query_step"] is not None:  # asked above that step's threshold
            t = min(log["query_step"], len(reference) - 1)
            expected = max(bundle.policy.query_threshold, config.u_thr * reference[t])
            assert log["threshold"] == pytest.approx(expected, rel=1e-5) and log["query_u"] > log["threshold"]
    with pytest.raises(ValueError, match="choose one"):
        ActiveConfig(query_threshold=3.0, retrain_every=0, step_reference_window=2)
    with pytest.raises(ValueError, match="pass active.retrain_every=0"):
        ActiveConfig(query_threshold=3.0)


def test_policy_step_reference_is_the_u_of_the_policys_own_solved_episodes(trained, demo_root, tmp_path):
    from lerobot_safari.calibration import per_step_reference
    from lerobot_safari.evaluation import rollout_policy
    from lerobot_safari.record.active import REFERENCE_SEED_OFFSET, ActiveSession, policy_step_reference
    from lerobot_safari.record.bundle import load_bundle

    root = tmp_path / "demos"
    shutil.copytree(demo_root, root)
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=2)
    active = ActiveConfig(
        gate="uncertainty", train_steps=300, retrain_every=1, max_tries=3, step_reference_window=2,
        step_reference_episodes=6,
    )  # fmt: skip
    policy, config = trained["policy"], trained["policy"].config
    bundle = SafariBundle(policy, trained["pre"], trained["post"])
    run_sim_active(config, active, env_cfg, REPO_ID, root, tmp_path / "active", 1, 300, pretrained=bundle)
    # the given policy's reference: u per step of the episodes it solves from starts 300 + offset ..
    assert bundle.step_reference_source == "policy"
    first = 300 + REFERENCE_SEED_OFFSET
    bc = copy.deepcopy(policy)
    bc.config.beta = 0.0  # the BC head, as it acts in the phase (active.actor="bc")
    results = rollout_policy(bc, trained["pre"], trained["post"], env_cfg, list(range(first, first + 6)))
    solved = [r.uncertainty for r in results if r.success]
    assert solved
    u, steps = np.concatenate(solved), np.concatenate([np.arange(len(x)) for x in solved])
    expected = per_step_reference(u, steps, 2, config.heldout_quantile)
    np.testing.assert_allclose(bundle.step_reference, expected, rtol=1e-5)
    logs = [json.loads(line) for line in (tmp_path / "active" / "episodes.jsonl").read_text().splitlines()]
    for log in logs:
        if log["query_step"] is not None and log["policy_demos"] == 12:  # the given policy asked
            t = min(log["query_step"], len(expected) - 1)
            assert log["threshold"] == pytest.approx(
                max(policy.query_threshold, config.u_thr * expected[t]), rel=1e-5
            )
    # a checkpoint the phase trained keeps its own policy reference, and where it came from
    for folder in sorted((tmp_path / "active" / "checkpoints").glob("demos_*")):
        kept = load_bundle(folder)
        assert kept.step_reference_source in ("policy", "policy: none solved") and kept.step_reference
    # on hardware (no sim) there is nothing to roll out in: a clear error
    session = ActiveSession(config, active, None, REPO_ID, None, 0, 1, tmp_path / "hw")
    with pytest.raises(ValueError, match="rolls the policy out in a simulator"):
        policy_step_reference(session, bundle)
    with pytest.raises(ValueError, match="set a window"):
        ActiveConfig(step_reference_episodes=4)


def test_recovery_steps_let_a_late_takeover_finish_past_the_horizon(trained):
    from lerobot_safari.record.gates import NeverGate

    class LateGate(RandomGate):  # takes over 3 steps before the task's horizon
        def reset(self, rng, max_steps):
            self.query_step = max_steps - 3

    policy, pre, post = trained["policy"], trained["pre"], trained["post"]
    env_cfg = SafariFetchPickPlaceEnv(perturb_steps=10)
    plain, recovering = sim_devices(env_cfg, "t"), sim_devices(env_cfg, "t", recovery_steps=50)
    assert plain.episodes.max_steps() == recovering.episodes.max_steps() == env_cfg.episode_length
    checked, recovered = 0, 0
    for seed in range(40, 60):
        before = run_episode(plain, LateGate(), seed, BCHeadActor(policy, pre, post), Judge(policy, pre))
        if before.query is None or before.success:  # the policy solved it before the takeover
            continue
        after = run_episode(recovering, LateGate(), seed, BCHeadActor(policy, pre, post), Judge(policy, pre))
        # the same policy steps, then the expert, who now has time past the horizon (to success, or to the end
        # of its recovery: not every state the policy leaves is recoverable)
        assert after.query.step == before.query.step == env_cfg.episode_length - 3
        assert len(before.frames) == env_cfg.episode_length and not before.success
        assert env_cfg.episode_length < len(after.frames) <= env_cfg.episode_length + 50
        assert after.success or len(after.frames) == env_cfg.episode_length + 50
        recovered += after.success
        np.testing.assert_allclose(
            np.stack([f[OBS_STATE] for f in after.frames[:47]]),
            np.stack([f[OBS_STATE] for f in before.frames[:47]]),
        )
        checked += 1
    assert checked >= 2 and recovered >= 1
    # the policy alone still stops at the task's horizon
    alone = run_episode(recovering, NeverGate(), 41, BCHeadActor(policy, pre, post), Judge(policy, pre))
    assert len(alone.frames) <= env_cfg.episode_length
    plain.disconnect()
    recovering.disconnect()
    with pytest.raises(ValueError, match="active.recovery_steps must be >= 0"):
        ActiveConfig(recovery_steps=-1)


def test_demo_from_names_its_choices():
    with pytest.raises(ValueError, match=r"active.demo_from must be one of \('query', 'start'\)"):
        ActiveConfig(demo_from="midway")
    with pytest.raises(ValueError, match=r"active.prefix must be one of \('drop', 'relabel'\)"):
        ActiveConfig(prefix="keep")
    with pytest.raises(ValueError, match="active.prefix='relabel' keeps the frames before a takeover"):
        ActiveConfig(prefix="relabel", demo_from="start")
    with pytest.raises(ValueError, match=r"active.miss_decay must be in \(0, 1\]"):
        ActiveConfig(miss_decay=1.5)


def test_ensemble_disagreement_is_zero_for_identical_members_only(trained):
    import copy

    import torch

    from lerobot_safari.judge import ensemble_disagreement

    policy = trained["policy"]
    batch = {OBS_STATE: trained["train_states"][:8]}
    same = ensemble_disagreement([policy, copy.deepcopy(policy)], batch)
    torch.testing.assert_close(same, torch.zeros(8), rtol=0, atol=0)
    other = copy.deepcopy(policy)
    with torch.no_grad():
        other.model.policy.net[-1].bias.add_(1.0)
    torch.testing.assert_close(ensemble_disagreement([policy, other], batch), torch.full((8,), 0.25))


ACTIVE_ARGS = [
    "--env.type=safari_fetch_pick_place",
    "--env.perturb_steps=10",
    "--mode=active",
    "--dataset.repo_id=local/active",
    "--active.initial_demos=5",
    "--active.n_heldout=1",
    "--active.train_steps=200",
    "--dataset.num_episodes=3",
]


@pytest.mark.slow
def test_safari_record_active_end_to_end_survives_sigkill_and_resumes(tmp_path):
    root, out = tmp_path / "demos", tmp_path / "demos_active"
    args = [*ACTIVE_ARGS, f"--dataset.root={root}"]
    proc = subprocess.Popen(
        [str(BIN / "safari-record"), *args], env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 300
    while committed_episodes(root) < 6 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    killed_at = committed_episodes(root)
    assert killed_at >= 6  # the 5 initial demos and at least one robot-requested demo were committed

    done = run("safari-record", *args, "--resume=true", cwd=tmp_path)
    assert "robot-requested demos added" in done.stdout
    demos = LeRobotDataset("local/active", root=root)
    assert demos.meta.total_episodes == 5 + 3  # the active phase's target, despite the kill
    # The card push_to_hub would upload says how the episodes were recorded.
    card = (root / "README.md").read_text()
    assert "safari-record --mode=active" in card and "- gate: uncertainty" in card
    assert "- robot-requested demos: 3" in card and "- initial (passive) demos: 5" in card
    rollouts = LeRobotDataset("local/active_rollouts", root=out / "rollouts")
    data = rollouts.hf_dataset.with_format("numpy")
    episode = np.asarray(data["episode_index"])
    seeds = np.asarray(data[EPISODE_SEED]).ravel()
    per_episode = [int(seeds[episode == e][0]) for e in range(rollouts.meta.total_episodes)]
    assert per_episode == sorted(set(per_episode))  # seeds continue after the kill, none reused
    intervention = np.asarray(data[INTERVENTION]).ravel().astype(bool)
    assert np.asarray(data[UNCERTAINTY]).dtype == np.float32 and intervention.any() and not intervention.all()
    # Demos hold expert frames only: each new demo is the takeover part of a rollout episode of the same seed.
    expert = make_expert("safari_fetch_pick_place")
    demo_data = demos.hf_dataset.with_format("numpy")
    demo_episode, demo_seed = (
        np.asarray(demo_data["episode_index"]),
        np.asarray(demo_data[EPISODE_SEED]).ravel(),
    )
    demo_states, demo_actions = np.stack(demo_data[OBS_STATE]), np.stack(demo_data[ACTION])
    for e in range(5, 8):
        rows = demo_episode == e
        seed = int(demo_seed[rows][0])
        assert seed in per_episode
        took_over = (seeds == seed) & intervention
        np.testing.assert_array_equal(np.stack(data[OBS_STATE])[took_over], demo_states[rows])
        np.testing.assert_allclose(
            np.stack([expert(s) for s in demo_states[rows]]), demo_actions[rows], atol=1e-6
        )
    summary = json.loads((out / "summary.json").read_text())
    logs = (out / "episodes.jsonl").read_text().splitlines()
    assert summary["active_episodes"] == rollouts.meta.total_episodes
    assert len(logs) >= rollouts.meta.total_episodes - 1  # at most the killed episode's line is missing
    # The episodes before the kill count in the summary of the resumed phase (their log lines restore them).
    asked = [json.loads(line)["query_step"] for line in logs]
    assert summary["query_steps"] == [q for q in asked if q is not None]
    assert summary["expert_frames"] == int(intervention.sum())  # every hand-over frame, before the kill too
    assert sorted((out / "checkpoints").glob("*.tmp")) == []  # a checkpoint killed mid-write was redone

    # Start from a trained, calibrated policy (--judge.path, as in safari-guard) with a CLI override of its config.
    from lerobot_safari import SafariPolicy

    model = sorted((out / "checkpoints").glob("demos_*"))[-1] / "pretrained_model"
    threshold = SafariPolicy.from_pretrained(model).query_threshold  # u_thr 1.5 x held-out q90
    run(
        "safari-record", *args, f"--judge.path={model}", "--judge.u_thr=0.75", "--active.retrain_every=0",
        "--dataset.num_episodes=1", f"--active.output_dir={tmp_path / 'from_path'}", "--active.max_tries=5",
        cwd=tmp_path,
    )  # fmt: skip
    logs = [json.loads(line) for line in (tmp_path / "from_path" / "episodes.jsonl").read_text().splitlines()]
    asked = [e for e in logs if e["threshold"] is not None]
    assert asked and all(abs(e["threshold"] - threshold / 2) < 1e-6 * threshold for e in asked)
    assert not (tmp_path / "from_path" / "checkpoints").exists()  # never retrained


@pytest.mark.slow
def test_hardware_path_parses_lerobot_devices_and_fails_clearly_without_them(tmp_path):
    (tmp_path / "hw").mkdir()  # the user's demos folder (from lerobot-record)
    proc = subprocess.run(
        [
            str(BIN / "safari-record"),
            "--mode=active",
            "--robot.type=so101_follower",
            "--robot.port=/dev/safari-no-such-port",
            "--teleop.type=so101_leader",
            "--teleop.port=/dev/safari-no-such-leader",
            "--dataset.repo_id=local/hw",
            f"--dataset.root={tmp_path / 'hw'}",
            "--play_sounds=false",
        ],
        env=ENV,
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("safari-record: error: could not connect the teleoperator")
    assert "on port '/dev/safari-no-such-leader'" in last and "Traceback" not in proc.stderr
    assert list((tmp_path / "hw").iterdir()) == []  # nothing written
