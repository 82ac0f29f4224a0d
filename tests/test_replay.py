"""The judge on recorded episodes (no sim): outcomes read from a dataset's columns, the replay of its frames, the
stop and query levels calibrated from it, and safari-report's traces."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import ACTION

from lerobot_safari.cli.guard import RecordedEpisodes, build_guard, calibrate_on_recorded, calibrate_stop
from lerobot_safari.envs.configs import SafariFetchPickPlaceEnv
from lerobot_safari.envs.factory import dataset_features, observation_to_frame
from lerobot_safari.evaluation import rollout_policy
from lerobot_safari.hub import write_policy_folder
from lerobot_safari.replay import OutcomeSource, first_crossing, recorded_outcomes
from lerobot_safari.seeds import validation_seeds

BIN = Path(sys.executable).parent
ENV_CFG = SafariFetchPickPlaceEnv()


class Capture(gym.Wrapper):
    """Keeps every observation an episode starts from or steps to, each action and each step's success."""

    episodes: list[dict] = []

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self.episode = {"observations": [observation], "actions": [], "success": []}
        Capture.episodes.append(self.episode)
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.episode["observations"].append(observation)
        self.episode["actions"].append(np.asarray(action, dtype=np.float32))
        self.episode["success"].append(bool(info["is_success"]))
        return observation, reward, terminated, truncated, info


def write_runs(root: Path, episodes: list[dict], intervention_from: list[int | None] | None = None) -> Path:
    """The captured episodes as a LeRobotDataset (the frame each action was taken from, the action, `next.success`,
    and optionally LeRobot's per-frame `intervention` from a given step on)."""
    features = {**dataset_features(ENV_CFG), "next.success": {"dtype": "bool", "shape": (1,), "names": None}}
    if intervention_from is not None:
        features["intervention"] = {"dtype": "bool", "shape": (1,), "names": None}
    dataset = LeRobotDataset.create("local/runs", fps=25, features=features, root=root, use_videos=False)
    for e, episode in enumerate(episodes):
        for t, action in enumerate(episode["actions"]):
            frame = {**observation_to_frame(ENV_CFG, episode["observations"][t]), ACTION: action, "task": "t",
                     "next.success": np.array([episode["success"][t]])}  # fmt: skip
            if intervention_from is not None:
                start = intervention_from[e]
                frame["intervention"] = np.array([start is not None and t >= start])
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture(scope="module")
def guard_and_runs(trained, tmp_path_factory):
    """A guard (SAFARI acting and judging), its sim calibration on 8 validation starts, and the same 8 rollouts
    recorded to a dataset."""
    tmp = tmp_path_factory.mktemp("replay")
    folder = write_policy_folder(trained["policy"], trained["pre"], trained["post"], tmp / "safari")
    guard, pre, post = build_guard(folder, folder)
    sim = calibrate_stop(guard, pre, post, ENV_CFG, 8, alpha=0.5)
    Capture.episodes = []
    seeds = validation_seeds(8)
    torch.manual_seed(seeds[0])  # as validation_rollouts seeds its rollouts
    online = rollout_policy(guard, pre, post, ENV_CFG, seeds, progress=False, env_wrapper=Capture)
    root = write_runs(tmp / "runs", Capture.episodes)
    return {
        "guard": (guard, pre, post),
        "sim": sim,
        "online": online,
        "root": root,
        "folder": folder,
        "tmp": tmp,
    }


def test_calibrating_from_recorded_rollouts_gives_the_sim_validations_levels(guard_and_runs):
    guard, pre, _ = guard_and_runs["guard"]
    online = guard_and_runs["online"]
    assert 0 < sum(r.success for r in online) < len(online)  # both outcomes, so the success column matters
    recorded = RecordedEpisodes("local/runs", guard_and_runs["root"], success_key="next.success")
    stop, query, measured = calibrate_on_recorded(guard, pre, recorded, alpha=0.5)
    sim_stop, sim_query, sim_measured = guard_and_runs["sim"]
    assert np.isfinite(sim_stop) and sim_query is not None
    assert stop == pytest.approx(sim_stop, rel=1e-5) and query == pytest.approx(sim_query, rel=1e-5)
    assert measured["validation_success"] == sim_measured["validation_success"]
    assert measured["recorded_episodes"] == 8
    assert (measured["band"] is None) == (sim_measured["band"] is None)  # the per-step band (stop_rule=band)
    if measured["band"] is not None:
        assert measured["band"] == pytest.approx(sim_measured["band"], rel=1e-5)


def test_outcomes_come_from_failed_episodes_a_success_column_or_the_first_intervention(tmp_path):
    runs = [{"observations": [{"agent_pos": np.full(28, t, np.float32)} for t in range(6)],
             "actions": [np.zeros(4, np.float32)] * 5, "success": [False] * 4 + [solved]}
            for solved in (True, False, True)]  # fmt: skip
    root = write_runs(tmp_path / "runs", runs, intervention_from=[None, None, 2])
    dataset = LeRobotDataset("local/runs", root=root)
    by_column = recorded_outcomes(dataset, OutcomeSource(success_key="next.success"))
    # episode 2 was solved, but a person took over at its step 2: not solved alone, trouble seen at step 2
    assert [(o.solved, o.trouble_step, o.frames) for o in by_column] == [(True, None, 5), (False, None, 5),
                                                                         (False, 2, 5)]  # fmt: skip
    by_takeover = recorded_outcomes(dataset, OutcomeSource())
    assert [o.solved for o in by_takeover] == [True, True, False]
    listed = recorded_outcomes(dataset, OutcomeSource(failed=[0], episodes=[0, 1]))
    assert [(o.episode, o.solved) for o in listed] == [(0, False), (1, True)]
    with pytest.raises(ValueError, match=r"episodes \[7\] are not in the dataset"):
        recorded_outcomes(dataset, OutcomeSource(failed=[7]))
    with pytest.raises(KeyError, match="no column 'done'"):
        recorded_outcomes(dataset, OutcomeSource(success_key="done"))


def test_first_crossing_is_the_first_step_strictly_above_the_level():
    assert first_crossing([0.1, 0.5, 0.9, 0.2], 0.5) == 2
    assert first_crossing([0.1, 0.2], 0.5) is None
    assert first_crossing([0.1, 9.0], float("inf")) is None and first_crossing([9.0], None) is None


@pytest.mark.slow
def test_safari_report_marks_where_the_guard_would_have_stopped_each_recorded_episode(guard_and_runs):
    out = guard_and_runs["tmp"] / "report"
    guard_dir = guard_and_runs["tmp"] / "guarded"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    for args in (
        ["safari-guard", f"--actor.path={guard_and_runs['folder']}", f"--judge.path={guard_and_runs['folder']}",
         f"--output_dir={guard_dir}", "--episodes.repo_id=local/runs", f"--episodes.root={guard_and_runs['root']}",
         "--episodes.success_key=next.success", "--false_stop_rate=0.5"],
        ["safari-report", f"--guard.path={guard_dir}", "--episodes.repo_id=local/runs",
         f"--episodes.root={guard_and_runs['root']}", "--episodes.success_key=next.success", f"--output_dir={out}"],
    ):  # fmt: skip
        proc = subprocess.run([str(BIN / args[0]), *args[1:]], env=env, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr[-4000:]
    config = json.loads((guard_dir / "config.json").read_text())
    assert config["stop_threshold"] == pytest.approx(guard_and_runs["sim"][0], rel=1e-5)
    report = json.loads((out / "report.json").read_text())
    online = guard_and_runs["online"]
    for episode, result in zip(report["episodes"], online, strict=True):
        np.testing.assert_allclose(
            episode["u"], result.uncertainty, rtol=1e-5
        )  # the replay's u is the sim's u
        assert episode["solved"] == result.success
        assert episode["stop_step"] == first_crossing(result.uncertainty, config["stop_threshold"])
    summary = report["summary"]
    failed = [r for r in online if not r.success]
    caught = [first_crossing(r.uncertainty, config["stop_threshold"]) is not None for r in failed]
    assert summary["failures"] == len(failed) and summary["failures_caught"]["rate"] == pytest.approx(
        np.mean(caught)
    )
    assert (out / "u_traces.png").stat().st_size > 1000
    assert len(list((out / "episodes").glob("episode_*.png"))) == 8


def test_the_default_learned_score_falls_back_to_u_on_recorded_episodes_of_one_outcome(
    guard_and_runs, demo_root
):
    from lerobot_safari.cli.guard import ReferenceFrames
    from tests.conftest import REPO_ID

    folder, root = guard_and_runs["folder"], guard_and_runs["root"]
    reference = ReferenceFrames(REPO_ID, demo_root, list(range(10)))
    guard, pre, _ = build_guard(folder, folder, score="learned", reference=reference)
    every_solved = RecordedEpisodes("local/runs", root, failed=[])
    with pytest.raises(ValueError, match="fit on calibration episodes of both outcomes"):
        calibrate_on_recorded(guard, pre, every_solved, alpha=0.5)  # --score=learned given: no fallback
    stop, query, measured = calibrate_on_recorded(guard, pre, every_solved, alpha=0.5, fallback=True)
    assert (
        guard.config.score == "u" and guard.failure_predictor is None and guard.config.failure_model is None
    )
    u_guard, u_pre, _ = build_guard(folder, folder)
    u_stop, u_query, _ = calibrate_on_recorded(u_guard, u_pre, every_solved, alpha=0.5)
    assert stop == pytest.approx(u_stop, rel=1e-6) and query == pytest.approx(u_query, rel=1e-6)
    # both outcomes: the learned judge is fit, its level in log-odds, no query level of its own
    guard, pre, _ = build_guard(folder, folder, score="learned", reference=reference)
    recorded = RecordedEpisodes("local/runs", root, success_key="next.success")
    stop, query, measured = calibrate_on_recorded(guard, pre, recorded, alpha=0.5, fallback=True)
    assert guard.config.score == "learned" and len(guard.config.failure_model["models"]) == 2
    assert query is None and np.isfinite(stop) and guard.failure_predictor.is_fit
