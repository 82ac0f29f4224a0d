"""The guarded policy: a LeRobot ACT acts, SAFARI judges and stops it, through LeRobot's own commands."""

import dataclasses
import json
import math

import numpy as np
import pytest
import torch

from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.experts import make_expert
from tests.test_cli import run, run_fails

SPLIT = SafariFetchPickPlaceEnv(perturb_steps=10, obs_layout="split")
# A small ACT that trains in reach of 2 CPU cores (docs/guard.md says why this size).
SMALL_ACT = [
    "--policy.type=act", "--policy.dim_model=64", "--policy.dim_feedforward=256", "--policy.n_heads=4",
    "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.n_vae_encoder_layers=1",
    "--policy.chunk_size=10", "--policy.n_action_steps=5", "--policy.optimizer_lr=1e-4",
]  # fmt: skip


def lerobot_train(policy_args: list[str], data, output_dir, steps: int):
    """Unpatched `lerobot-train` on the guard's demos; the checkpoint folder it wrote."""
    run(
        "lerobot-train", *policy_args, "--dataset.repo_id=local/guard_demos", f"--dataset.root={data}",
        f"--output_dir={output_dir}", f"--steps={steps}", "--batch_size=8", f"--save_freq={steps}",
        "--num_workers=0", "--policy.device=cpu", "--policy.push_to_hub=false", cwd=output_dir.parent,
    )  # fmt: skip
    return output_dir / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    """Split-layout demos, an ACT trained by lerobot-train, a SAFARI judge, and safari-guard's folder."""
    from lerobot_safari import SafariConfig
    from lerobot_safari.hub import write_policy_folder
    from lerobot_safari.record.durable import DurableRecorder
    from lerobot_safari.record.loop import record_expert_episodes
    from lerobot_safari.training import train_and_calibrate

    tmp = tmp_path_factory.mktemp("guard")
    data = tmp / "demos"
    recorder = DurableRecorder.create("local/guard_demos", data, SPLIT)
    record_expert_episodes(SPLIT, recorder, make_expert(SPLIT.type), 8, range(200, 900), "pick and place")
    recorder.close()
    actor = lerobot_train(SMALL_ACT, data, tmp / "act", steps=20)
    judge = train_and_calibrate(
        SafariConfig(device="cpu"), "local/guard_demos", data, list(range(6)), [6, 7], 300
    )
    judge_dir = write_policy_folder(judge.policy, judge.preprocessor, judge.postprocessor, tmp / "judge")
    out = tmp / "guarded"
    proc = run(
        "safari-guard", f"--actor.path={actor}", f"--judge.path={judge_dir}", f"--output_dir={out}",
        "--env.type=safari_fetch_pick_place", "--env.obs_layout=split", "--env.perturb_steps=10",
        "--validation_episodes=4", "--false_stop_rate=0.5", cwd=tmp,
    )  # fmt: skip
    return {"tmp": tmp, "actor": actor, "judge": judge_dir, "out": out, "stdout": proc.stdout}


@pytest.mark.slow
def test_unpatched_lerobot_eval_runs_the_guarded_act(guarded):
    out = guarded["tmp"] / "eval"
    proc = run(
        "lerobot-eval", f"--policy.path={guarded['out']}", "--env.type=safari_fetch_pick_place",
        "--env.obs_layout=split", "--env.perturb_steps=10", "--eval.n_episodes=2", "--eval.batch_size=2",
        f"--output_dir={out}", cwd=guarded["tmp"],
    )  # fmt: skip
    info = json.loads((out / "eval_info.json").read_text())
    assert 0 <= info["overall"]["pc_success"] <= 100 and info["overall"]["n_episodes"] == 2
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_the_guard_folder_loads_and_acts_as_its_actor_until_the_judge_stops_it(guarded):
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari.envs.factory import make_env
    from lerobot_safari.modeling_safari_guard import SafariGuardPolicy, load_part

    folder = guarded["out"]
    names = sorted(p.name for p in folder.iterdir())
    assert {"config.json", "README.md", "actor", "judge", "policy_preprocessor.json"} <= set(names)
    config = json.loads((folder / "config.json").read_text())
    assert config["type"] == "safari_guard" and config["actor_type"] == "act"
    assert config["calibration"]["validation_seeds"] == [3000, 3003] and config["stop_threshold"] is not None
    assert (
        "query_threshold" not in config["calibration"] and "stop_threshold" not in config["calibration"]
    )  # the levels live once, in the config's own fields
    assert (
        "act" in (folder / "README.md").read_text() and "stop threshold" in (folder / "README.md").read_text()
    )

    guard = SafariGuardPolicy.from_pretrained(folder)
    pre, post = make_pre_post_processors(guard.config, pretrained_path=str(folder))
    actor, actor_pre, actor_post = load_part(guarded["actor"])
    env = make_env(SPLIT)
    obs, _ = env.reset(seed=1000)
    batch = pre(preprocess_observation({k: v[None] for k, v in obs.items()}))
    guard.config.stop_threshold = float("inf")  # never stops: the actor's own action
    guard.reset()
    actor.reset()
    torch.manual_seed(0)
    ours = post(guard.select_action(batch))
    torch.manual_seed(0)
    alone = actor_post(actor.select_action(actor_pre(dict(batch))))
    torch.testing.assert_close(ours, alone)
    assert guard.last_uncertainty.shape == (1,) and bool(torch.isfinite(guard.last_uncertainty).all())
    guard.config.stop_threshold = 0.0  # every state predicts a failure: the stop engages now
    guard.reset()
    stopped = post(guard.select_action(batch))
    np.testing.assert_allclose(stopped.numpy(), 0.0)
    assert guard.stop_steps == [0] and bool(guard.failure_predicted[0])
    # a band (one level per step since reset, its last past its end): the stop fires at the first step whose u
    # is over that step's level, here step 2, and stays (sticky)
    guard.config.stop_band = [1e30, 1e30, 1e-30]
    assert guard.stop_levels(5) == [1e30, 1e30, 1e-30, 1e-30, 1e-30]
    guard.reset()
    actions = []
    for _ in range(4):
        actions.append(post(guard.select_action(batch)))
    assert guard.stop_steps == [2] and all(float(a.abs().sum()) == 0 for a in actions[2:])
    assert float(actions[0].abs().sum()) > 0
    env.close()


@pytest.mark.slow
def test_a_flat_layout_guard_runs_its_split_layout_act_in_unpatched_lerobot_rollout(guarded):
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari.envs.factory import make_env
    from lerobot_safari.modeling_safari_guard import SafariGuardPolicy
    from tests.test_rollout import rollout

    tmp, flat = guarded["tmp"], guarded["tmp"] / "guarded_flat"
    run(
        "safari-guard", f"--actor.path={guarded['actor']}", f"--judge.path={guarded['judge']}",
        f"--output_dir={flat}", "--env.type=safari_fetch_pick_place", "--obs_layout=flat", cwd=tmp,
    )  # fmt: skip
    features = json.loads((flat / "config.json").read_text())["input_features"]
    assert list(features) == ["observation.state"] and features["observation.state"]["shape"] == [28]
    assert "robot dims" in (flat / "README.md").read_text()
    # The same ACT and judge fed the same states, whole (flat guard) and split (the split guard): the same
    # action and u at every step.
    guards = {}
    for name, folder in (("flat", flat), ("split", guarded["out"])):
        guard = SafariGuardPolicy.from_pretrained(folder)
        guard.config.stop_threshold = float("inf")
        guard.reset()
        guards[name] = guard, *make_pre_post_processors(guard.config, pretrained_path=str(folder))
    envs = {
        "flat": make_env(SafariFetchPickPlaceEnv(perturb_steps=10)),
        "split": make_env(SPLIT),
    }
    obs = {name: env.reset(seed=1002)[0] for name, env in envs.items()}
    for _ in range(7):
        acted = {}
        for name, (guard, pre, post) in guards.items():
            action = post(
                guard.select_action(pre(preprocess_observation({k: v[None] for k, v in obs[name].items()})))
            )
            acted[name] = action, guard.last_uncertainty
        torch.testing.assert_close(acted["flat"], acted["split"])
        obs = {name: env.step(acted[name][0][0].numpy())[0] for name, env in envs.items()}
    for env in envs.values():
        env.close()
    # Through LeRobot's deploy command on the sim robot (flat state only): ACT acts, and the stop holds.
    acting, stopped = tmp / "flat_acting.jsonl", tmp / "flat_stopped.jsonl"
    rollout(tmp, flat, acting, "--policy.stop_threshold=1e30")
    rollout(tmp, flat, stopped, "--policy.stop_threshold=0.0")
    runs = [[json.loads(line) for line in path.read_text().splitlines()] for path in (acting, stopped)]
    assert all(len(episodes) >= 1 for episodes in runs)
    assert all(e["zero_actions"] == 0 for e in runs[0])
    assert all(e["zero_actions"] == e["steps"] == 50 and not e["success"] for e in runs[1])


@pytest.mark.slow
def test_a_flat_layout_guard_names_a_part_not_trained_on_the_split_layout(guarded):
    from lerobot_safari.cli.guard import build_guard, flat_layout
    from lerobot_safari.envs.configs import SafariFetchStackEnv

    _, robot, feature = flat_layout(SafariFetchPickPlaceEnv())
    guard, _, _ = build_guard(guarded["actor"], guarded["judge"], flat=(robot, feature))
    with pytest.raises(ValueError, match="reads the whole state as 'observation.state' \\(28 dims"):
        guard.parts_batch({"observation.state": torch.zeros(1, 27)})
    flat = {"observation.state": torch.randn(2, 28)}  # a batch already split passes as it is
    split = guard.parts_batch(flat)
    assert guard.parts_batch(split) is split
    torch.testing.assert_close(guard.judge_uncertainty(split), guard.judge_uncertainty(flat))
    _, robot, feature = flat_layout(SafariFetchStackEnv())  # the stack's dims: not this ACT's
    with pytest.raises(ValueError, match="train it on the split layout of the same task"):
        build_guard(guarded["actor"], guarded["judge"], flat=(robot, feature))


@pytest.mark.slow
def test_the_intent_score_imagines_the_actors_own_chunk_through_the_judge(guarded):
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari.envs.factory import make_env
    from lerobot_safari.imagination import intent_uncertainty
    from lerobot_safari.modeling_safari_guard import SafariGuardPolicy, actor_intent

    guard = SafariGuardPolicy.from_pretrained(guarded["out"])
    pre, _ = make_pre_post_processors(guard.config, pretrained_path=str(guarded["out"]))
    env = make_env(SPLIT)
    obs, _ = env.reset(seed=1001)
    env.close()
    batch = pre(preprocess_observation({k: v[None] for k, v in obs.items()}))
    u = guard.judge_uncertainty(batch)
    guard.config.score = "intent"
    intent = guard.judge_uncertainty(batch)
    judge, horizon = guard.judge, guard.judge.config.imagination_horizon
    chunk = guard.actor_post(guard.actor.predict_action_chunk(guard.actor_pre(dict(batch))))
    state = judge.current_state(guard.judge_pre({k: batch[k] for k in judge.config.input_features}))
    expected = intent_uncertainty(
        judge.model.dynamics, judge.model.dae, state, judge.normalized_action(chunk[:, :horizon])
    )
    torch.testing.assert_close(intent, expected)
    assert not torch.allclose(intent, u)  # the actor's chunk is not the judge's BC head
    guard.config.score = "u_now"
    torch.testing.assert_close(guard.judge_uncertainty(batch), judge.judge.u_now(state))
    guard.config.score = "chunk_shift"  # the actor's chunk against its chunk of the step before
    guard.reset()
    assert guard.judge_uncertainty(batch).tolist() == [0.0]  # no chunk before the first step
    actor_chunk = guard.actor_post(actor_intent(guard.actor, guard.actor_pre(dict(batch))))
    env = make_env(SPLIT)
    env.reset(seed=1001)
    moved, *_ = env.step(chunk[0, 0].numpy())
    env.close()
    batch2 = pre(preprocess_observation({k: v[None] for k, v in moved.items()}))
    state2 = judge.current_state(guard.judge_pre({k: batch2[k] for k in judge.config.input_features}))
    chunk2 = guard.actor_post(actor_intent(guard.actor, guard.actor_pre(dict(batch2))))
    expected = judge.judge.score("chunk_shift", state2, chunk=chunk2, previous_chunk=actor_chunk)
    torch.testing.assert_close(guard.judge_uncertainty(batch2), expected)
    assert float(expected) > 0
    # uncalibrated, a score outside u's units has no level (the judge's are u levels): it never stops
    guard.config.stop_threshold = guard.config.query_threshold = None
    assert guard.failure_threshold == guard.query_threshold == math.inf
    guard.config.score = "u"
    assert (guard.failure_threshold, guard.query_threshold) == (
        judge.failure_threshold,
        judge.query_threshold,
    )
    parts = {
        "actor": (guard.actor, guard.actor_pre, guard.actor_post),
        "judge": (judge, guard.judge_pre, None),
    }
    assert not judge.judge.has_ensemble
    with pytest.raises(ValueError, match="score 'ensemble' needs a judge trained with a dynamics ensemble"):
        type(guard)(dataclasses.replace(guard.config, score="ensemble"), **parts)
    with pytest.raises(ValueError, match="score must be one of"):
        type(guard.config)(score="vibes", output_features=guard.config.output_features)


def test_safari_guard_names_the_missing_part(tmp_path):
    from lerobot_safari.cli.guard import PartPath, SafariGuardCliConfig

    with pytest.raises(ValueError, match="--judge.path is required"):
        SafariGuardCliConfig(actor=PartPath("a"), output_dir=tmp_path)
    with pytest.raises(ValueError, match="--validation_episodes needs --env.type"):
        SafariGuardCliConfig(
            actor=PartPath("a"), judge=PartPath("j"), output_dir=tmp_path, validation_episodes=5
        )


@pytest.mark.slow
def test_robot_gated_dagger_with_act_acting_and_safari_judging(guarded):
    import shutil

    from lerobot.datasets import LeRobotDataset

    root, out = guarded["tmp"] / "dagger_demos", guarded["tmp"] / "dagger_active"
    shutil.copytree(guarded["tmp"] / "demos", root)
    run(
        "safari-record", "--mode=active", "--env.type=safari_fetch_pick_place", "--env.obs_layout=split",
        "--env.perturb_steps=10", "--dataset.repo_id=local/guard_demos", f"--dataset.root={root}",
        f"--actor.path={guarded['actor']}", f"--judge.path={guarded['judge']}", "--judge.u_thr=0.5",
        "--active.retrain_every=0", "--dataset.num_episodes=1", "--active.max_tries=3",
        f"--active.output_dir={out}", cwd=guarded["tmp"],
    )  # fmt: skip
    logs = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    rollouts = LeRobotDataset("local/guard_demos_rollouts", root=out / "rollouts")
    data = rollouts.hf_dataset.with_format("numpy")
    assert rollouts.meta.total_episodes == len(logs) >= 1
    assert "observation.environment_state" in rollouts.meta.features
    for e, log in enumerate(logs):  # the actor's frames, then (after a query) the expert's, never back
        flags = np.asarray(data["intervention"]).ravel()[np.asarray(data["episode_index"]) == e].astype(bool)
        step = log["query_step"]
        assert (
            not flags[: step if step is not None else len(flags)].any() and flags[step or len(flags) :].all()
        )
    assert "LeRobot policy" in (root / "README.md").read_text()
    # the deployed guard itself collects: its actor acts, its judge asks where the guard would stop
    guard_root, guard_out = guarded["tmp"] / "guard_dagger_demos", guarded["tmp"] / "guard_dagger_active"
    shutil.copytree(guarded["tmp"] / "demos", guard_root)
    common = [
        "safari-record", "--mode=active", "--env.type=safari_fetch_pick_place", "--env.obs_layout=split",
        "--env.perturb_steps=10", "--dataset.repo_id=local/guard_demos", f"--dataset.root={guard_root}",
        f"--guard.path={guarded['out']}", "--dataset.num_episodes=1", "--active.max_tries=2",
        f"--active.output_dir={guard_out}",
    ]  # fmt: skip
    assert "pass --active.retrain_every=0" in run_fails(*common, cwd=guarded["tmp"])
    run(*common, "--active.retrain_every=0", cwd=guarded["tmp"])
    config = json.loads((guarded["out"] / "config.json").read_text())
    asks = config["query_threshold"] if config["query_threshold"] is not None else config["stop_threshold"]
    assert json.loads((guard_out / "active_state.json").read_text())["query_threshold"] == asks
    for log in [json.loads(line) for line in (guard_out / "episodes.jsonl").read_text().splitlines()]:
        assert log["threshold"] is None or log["threshold"] == pytest.approx(asks)
    # ACT then learns from its corrections, from its checkpoint, with LeRobot's own trainer
    run(
        "lerobot-train", f"--policy.path={guarded['actor']}", "--dataset.repo_id=local/guard_demos",
        f"--dataset.root={root}", f"--output_dir={guarded['tmp'] / 'act_dagger'}", "--steps=2", "--batch_size=8",
        "--save_freq=2", "--num_workers=0", "--policy.device=cpu", "--policy.push_to_hub=false", cwd=guarded["tmp"],
    )  # fmt: skip
    from lerobot_safari.modeling_safari_guard import load_part

    before = load_part(guarded["actor"])[0].state_dict()
    after = load_part(guarded["tmp"] / "act_dagger" / "checkpoints" / "last" / "pretrained_model")[
        0
    ].state_dict()
    assert before.keys() == after.keys()
    assert any(not torch.equal(before[k], after[k]) for k in before if before[k].is_floating_point())


def test_the_active_loop_asks_at_the_guards_query_threshold_else_at_its_stop(guarded, tmp_path):
    import shutil

    from lerobot_safari.cli.record import GuardPath, SafariDatasetRecordConfig, SafariRecordConfig, use_guard
    from lerobot_safari.record.active import ActiveConfig

    folder = tmp_path / "guard"
    shutil.copytree(guarded["out"], folder)
    config = json.loads((folder / "config.json").read_text())
    for query, asks in ((2.5, 2.5), (None, config["stop_threshold"])):
        (folder / "config.json").write_text(json.dumps(config | {"query_threshold": query}))
        cfg = SafariRecordConfig(
            mode="active", dataset=SafariDatasetRecordConfig(root=tmp_path / "demos"),
            guard=GuardPath(path=str(folder)), active=ActiveConfig(retrain_every=0),
        )  # fmt: skip
        use_guard(cfg)
        assert cfg.active.query_threshold == asks
    (folder / "config.json").write_text(json.dumps(config | {"query_threshold": -1.0}))
    with pytest.raises(Exception) as bad:  # draccus wraps the config's own error in its ParsingError
        use_guard(SafariRecordConfig(mode="active", dataset=SafariDatasetRecordConfig(root=tmp_path / "demos"),
                                     guard=GuardPath(path=str(folder))))  # fmt: skip
    assert "query_threshold must be a finite u level > 0" in str(bad.value.__cause__ or bad.value)


# A small diffusion policy (LeRobot's `diffusion`, its DDPM U-Net with 2 observation steps): the guard runs any
# LeRobot policy, a stochastic one included.
SMALL_DIFFUSION = [
    "--policy.type=diffusion", "--policy.down_dims=[32,64]", "--policy.n_obs_steps=2", "--policy.horizon=8",
    "--policy.n_action_steps=2", "--policy.num_inference_steps=2", "--policy.diffusion_step_embed_dim=32",
]  # fmt: skip


@pytest.fixture(scope="module")
def guarded_diffusion(guarded):
    """The same demos and judge, a diffusion policy trained by lerobot-train as the actor, judged by its intent."""
    tmp = guarded["tmp"]
    actor = lerobot_train(SMALL_DIFFUSION, tmp / "demos", tmp / "diffusion", steps=10)
    out = tmp / "guarded_diffusion"
    run(
        "safari-guard", f"--actor.path={actor}", f"--judge.path={guarded['judge']}", f"--output_dir={out}",
        "--score=intent", "--env.type=safari_fetch_pick_place", "--env.obs_layout=split", "--env.perturb_steps=10",
        "--validation_episodes=2", "--false_stop_rate=0.5", cwd=tmp,
    )  # fmt: skip
    return {"tmp": tmp, "actor": actor, "out": out}


@pytest.mark.slow
def test_unpatched_lerobot_eval_runs_a_guarded_diffusion_policy(guarded_diffusion):
    tmp, out = guarded_diffusion["tmp"], guarded_diffusion["tmp"] / "eval_diffusion"
    proc = run(
        "lerobot-eval", f"--policy.path={guarded_diffusion['out']}", "--env.type=safari_fetch_pick_place",
        "--env.obs_layout=split", "--env.perturb_steps=10", "--eval.n_episodes=2", "--eval.batch_size=2",
        f"--output_dir={out}", cwd=tmp,
    )  # fmt: skip
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2 and "Traceback" not in proc.stderr
    config = json.loads((guarded_diffusion["out"] / "config.json").read_text())
    assert config["actor_type"] == "diffusion" and config["score"] == "intent"


@pytest.mark.slow
def test_judging_a_diffusion_policy_by_its_intent_leaves_its_sampling_untouched(guarded_diffusion):
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari.envs.factory import make_env
    from lerobot_safari.modeling_safari_guard import SafariGuardPolicy, load_part

    folder = guarded_diffusion["out"]
    guard = SafariGuardPolicy.from_pretrained(folder)
    pre, post = make_pre_post_processors(guard.config, pretrained_path=str(folder))
    actor, actor_pre, actor_post = load_part(guarded_diffusion["actor"])
    guard.config.stop_threshold = float("inf")  # never stops: every action is the actor's own
    guard.reset()
    actor.reset()
    env = make_env(SPLIT)
    obs, _ = env.reset(seed=1002)
    batches, ours = [], []
    torch.manual_seed(0)
    for _ in range(6):  # n_action_steps 2: the actor samples a new chunk every other step
        batches.append(pre(preprocess_observation({k: v[None] for k, v in obs.items()})))
        ours.append(post(guard.select_action(batches[-1])))
        assert bool(torch.isfinite(guard.last_uncertainty).all())
        obs, *_ = env.step(ours[-1][0].numpy())
    env.close()
    torch.manual_seed(0)  # the actor alone on the same frames, from the same random stream
    alone = [actor_post(actor.select_action(actor_pre(dict(batch)))) for batch in batches]
    torch.testing.assert_close(torch.cat(ours), torch.cat(alone))


@pytest.mark.slow
def test_chunk_spread_samples_a_diffusion_policys_chunks_in_one_pass_off_its_random_stream(
    guarded_diffusion, guarded
):
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari.envs.factory import make_env
    from lerobot_safari.modeling_safari_guard import SafariGuardPolicy, load_part, sampled_chunks

    folder = guarded_diffusion["out"]
    guard = SafariGuardPolicy.from_pretrained(folder)
    pre, post = make_pre_post_processors(guard.config, pretrained_path=str(folder))
    actor, actor_pre, actor_post = load_part(guarded_diffusion["actor"])
    guard.config.score, guard.config.spread_samples = "chunk_spread", 4
    guard.config.stop_threshold = float("inf")  # never stops: every action is the actor's own
    guard.reset()
    actor.reset()
    env = make_env(SPLIT)
    obs, _ = env.reset(seed=1003)
    batches, ours, spreads = [], [], []
    torch.manual_seed(0)
    for _ in range(4):
        batches.append(pre(preprocess_observation({k: v[None] for k, v in obs.items()})))
        ours.append(post(guard.select_action(batches[-1])))
        spreads.append(float(guard.last_uncertainty))
        obs, *_ = env.step(ours[-1][0].numpy())
    env.close()
    torch.manual_seed(0)  # the actor alone on the same frames, from the same random stream
    alone = [actor_post(actor.select_action(actor_pre(dict(batch)))) for batch in batches]
    torch.testing.assert_close(torch.cat(ours), torch.cat(alone))
    assert all(math.isfinite(x) and x > 0 for x in spreads)  # diffusion samples its noise: its chunks differ
    # the samples, by hand: the same seed gives the same 4 chunks, its queues are left as they were, and the
    # score is their variance in the judge's normalized units
    queues = {k: [x.clone() for x in q] for k, q in guard.actor._queues.items()}
    normalized = guard.actor_pre(dict(batches[-1]))
    drawn = sampled_chunks(guard.actor, normalized, 4, seed=0)
    assert drawn.shape[:2] == (4, 1) and torch.equal(
        drawn, sampled_chunks(guard.actor, normalized, 4, seed=0)
    )
    assert not torch.equal(drawn[0], drawn[1])
    assert {k: len(q) for k, q in guard.actor._queues.items()} == {k: len(q) for k, q in queues.items()}
    assert all(
        torch.equal(a, b) for k, q in queues.items() for a, b in zip(q, guard.actor._queues[k], strict=True)
    )
    raw = guard.actor_post(drawn.flatten(0, 1)).reshape(drawn.shape)
    normalized_samples = guard.judge.normalized_action(raw)
    expected = normalized_samples.var(dim=0, unbiased=False).mean(dim=(-2, -1))
    judge = guard.judge
    state = judge.current_state(guard.judge_pre({k: batches[-1][k] for k in judge.config.input_features}))
    torch.testing.assert_close(judge.judge.score("chunk_spread", state, samples=raw), expected)
    # ACT at inference (no VAE sampling) is deterministic: its chunks do not spread
    act_guard = SafariGuardPolicy.from_pretrained(guarded["out"])
    act_guard.config.score = "chunk_spread"
    assert act_guard.judge_uncertainty(batches[0]).tolist() == [0.0]


# SAFARI's learned judge in the guard (score "learned"): the guard's demos replayed as the actor's recorded
# episodes, four of them declared failed so that both folds' complements hold both outcomes.
LEARNED_FAILED = [1, 3, 4, 6]


@pytest.fixture(scope="module")
def guarded_learned(guarded):
    tmp = guarded["tmp"]
    out = tmp / "guarded_learned"
    proc = run(
        "safari-guard", f"--actor.path={guarded['actor']}", f"--judge.path={guarded['judge']}", f"--output_dir={out}",
        "--score=learned", "--reference.repo_id=local/guard_demos", f"--reference.root={tmp / 'demos'}",
        "--reference.episodes=[0,1,2,3,4,5]", "--episodes.repo_id=local/guard_demos", f"--episodes.root={tmp / 'demos'}",
        f"--episodes.failed={LEARNED_FAILED}", "--false_stop_rate=0.5", cwd=tmp,
    )  # fmt: skip
    return {"out": out, "stdout": proc.stdout}


@pytest.mark.slow
def test_the_learned_guard_stops_on_the_failure_log_odds_it_was_fit_to_and_reloads_to_the_same(
    guarded, guarded_learned
):
    from lerobot.datasets import LeRobotDataset
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari.calibration import (
        conformal_threshold,
        cross_fit_failure_logits,
        mean_logits,
        score_features,
    )
    from lerobot_safari.modeling_safari_guard import SafariGuardPolicy
    from lerobot_safari.replay import OutcomeSource, episode_rows, frame_batch, recorded_outcomes, replay

    folder = guarded_learned["out"]
    config = json.loads((folder / "config.json").read_text())
    model = config["failure_model"]
    assert config["score"] == "learned" and (folder / "failure_predictor.safetensors").is_file()
    assert model["scores"] == [
        "u",
        "u_now",
        "intent",
        "knn",
        "chunk_shift",
        "rnd",
    ]  # a judge of one dynamics net
    assert len(model["models"]) == 2 and len(model["models"][0]["weights"]) == 2 * len(model["scores"]) + 1
    assert config["query_threshold"] is None and config["calibration"]["validation_success"] == 0.5

    guard = SafariGuardPolicy.from_pretrained(folder)
    # no query level of its own: it asks at its stop, never at the judge's u level (another scale)
    assert guard.query_threshold == guard.failure_threshold == config["stop_threshold"]
    pre, _ = make_pre_post_processors(guard.config, pretrained_path=str(folder))
    dataset = LeRobotDataset("local/guard_demos", root=guarded["tmp"] / "demos")
    results = replay(
        guard, pre, dataset, recorded_outcomes(dataset, OutcomeSource(LEARNED_FAILED)), progress=False
    )
    features = [score_features([r.scores[s] for s in model["scores"]]) for r in results]
    # online (running maxima and the step since reset) the guard scores what the fold models give offline
    for r, x in zip(results, features, strict=True):
        np.testing.assert_allclose(r.uncertainty, mean_logits(model["models"], x), rtol=0, atol=1e-9)
    # the reloaded guard's scores (its knn reference, its rnd networks) refit to the stored level: the conformal
    # level of the successes' out-of-fold log-odds
    failed = [not r.success for r in results]
    assert failed == [i in LEARNED_FAILED for i in range(8)]
    oof = cross_fit_failure_logits(features, failed, [])[0]
    level = conformal_threshold([x.max() for x, f in zip(oof, failed, strict=True) if not f], 0.5)
    assert level == pytest.approx(config["stop_threshold"], abs=1e-9)

    # the stop fires at the first step whose log-odds is over the level, and stays
    trace = np.asarray(results[0].uncertainty)
    guard.config.stop_threshold = float(np.median(trace))
    first = int(np.flatnonzero(trace > guard.config.stop_threshold)[0])
    guard.reset()
    for row in range(first + 2):
        index = int(episode_rows(dataset)[0][row])
        guard.select_action(pre(frame_batch(dataset[index], list(guard.config.input_features))))
    assert guard.stop_steps == [first]


@pytest.mark.slow
def test_safari_report_plots_the_learned_guards_log_odds_and_stops_where_they_cross(guarded, guarded_learned):
    from lerobot_safari.replay import first_crossing

    tmp, out = guarded["tmp"], guarded["tmp"] / "report_learned"
    run(
        "safari-report", f"--guard.path={guarded_learned['out']}", "--episodes.repo_id=local/guard_demos",
        f"--episodes.root={tmp / 'demos'}", f"--episodes.failed={LEARNED_FAILED}", f"--output_dir={out}", cwd=tmp,
    )  # fmt: skip
    report = json.loads((out / "report.json").read_text())
    stop = json.loads((guarded_learned["out"] / "config.json").read_text())["stop_threshold"]
    assert report["score"] == "learned" and report["summary"]["stop_level"] == pytest.approx(stop)
    traces = [e["u"] for e in report["episodes"]]
    assert min(min(t) for t in traces) < 0  # log-odds, not u: a log axis would drop them
    assert [e["stop_step"] for e in report["episodes"]] == [first_crossing(t, stop) for t in traces]
    assert [e["solved"] for e in report["episodes"]] == [i not in LEARNED_FAILED for i in range(8)]
    assert (out / "u_traces.png").stat().st_size > 1000


@pytest.mark.slow
def test_unpatched_lerobot_eval_runs_the_learned_guard(guarded, guarded_learned):
    out = guarded["tmp"] / "eval_learned"
    run(
        "lerobot-eval", f"--policy.path={guarded_learned['out']}", "--env.type=safari_fetch_pick_place",
        "--env.obs_layout=split", "--env.perturb_steps=10", "--eval.n_episodes=1", "--eval.batch_size=1",
        f"--output_dir={out}", cwd=guarded["tmp"],
    )  # fmt: skip
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


def test_safari_guard_chooses_learned_where_it_can_be_fit_else_u(tmp_path):
    from lerobot_safari.cli.guard import (
        PartPath,
        RecordedEpisodes,
        ReferenceFrames,
        SafariGuardCliConfig,
        chosen_score,
    )

    judge = tmp_path / "judge"  # a folder without lerobot-train's train_config.json
    judge.mkdir()

    def cfg(**kw):
        return SafariGuardCliConfig(
            actor=PartPath("a"), judge=PartPath(str(judge)), output_dir=tmp_path, **kw
        )

    recorded = RecordedEpisodes(repo_id="me/runs", failed=[0])
    reference = ReferenceFrames(repo_id="me/demos")
    assert chosen_score(cfg())[0] == "u"  # nothing to fit on
    assert chosen_score(cfg(episodes=recorded))[0] == "u"  # no training frames of the judge
    assert chosen_score(cfg(episodes=recorded, reference=reference)) == ("learned", reference)
    assert chosen_score(cfg(episodes=recorded, reference=reference, score="u"))[0] == "u"
    with pytest.raises(ValueError, match="--score=learned is fit on labelled calibration episodes"):
        cfg(score="learned")
    with pytest.raises(ValueError, match="--score must be one of"):
        cfg(score="knn")
    # a score outside u's units has no level of the judge's own: it must be calibrated
    with pytest.raises(ValueError, match="--score=chunk_shift is not in u's units"):
        cfg(score="chunk_shift")
    assert (
        cfg(score="intent").score == "intent"
        and cfg(score="chunk_shift", episodes=recorded).score == "chunk_shift"
    )


def test_the_learned_score_refuses_episodes_of_one_outcome():
    from types import SimpleNamespace

    from lerobot_safari.cli.guard import fit_learned, learnable
    from lerobot_safari.evaluation import EpisodeResult

    episodes = [
        EpisodeResult(i, i != 2, 3, None, False, [1.0] * 3, scores={"u": [1.0] * 3}) for i in range(6)
    ]
    guard = SimpleNamespace(failure_predictor=SimpleNamespace(scores=["u"]))
    assert not learnable(episodes)  # one failure: the fold holding it leaves a complement of successes only
    with pytest.raises(ValueError, match="got 5 successes and 1 failures"):
        fit_learned(guard, episodes, 0.1)
    episodes[3].success = False
    assert learnable(episodes)  # a failure in each fold
