"""SAFARI on data shaped like LeRobot users' own: written with LeRobot's dataset writer, trained with
lerobot-train, evaluated with lerobot-eval (a user task defined outside this package) or acted on offline."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

BIN = Path(sys.executable).parent
PLUGIN_DIR = Path(__file__).parent / "user_task"
ENV = {
    **os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1",
    "PYTHONPATH": os.pathsep.join([str(PLUGIN_DIR), os.environ.get("PYTHONPATH", "")]),
}  # fmt: skip


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], cwd=cwd, env=ENV, capture_output=True, text=True)
    assert proc.returncode == 0, (
        f"{args[0]} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    )
    return proc


def train(dataset: Path, repo_id: str, out: Path, steps: int, *extra: str, batch_size: int = 64) -> Path:
    run(
        "lerobot-train", "--policy.type=safari", f"--dataset.repo_id={repo_id}", f"--dataset.root={dataset}",
        f"--output_dir={out}", f"--steps={steps}", f"--batch_size={batch_size}", f"--save_freq={steps}",
        "--num_workers=0",
        "--policy.device=cpu", "--policy.push_to_hub=false", *extra, cwd=out.parent,
    )  # fmt: skip
    return out / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def reach_dataset(tmp_path_factory):
    """Expert demos of the plugin task, written with LeRobot's own writer: the goal only in environment_state."""
    sys.path.insert(0, str(PLUGIN_DIR))
    try:
        from safari_reach_plugin import ReachGoalEnv, expert_action
    finally:
        sys.path.remove(str(PLUGIN_DIR))
    root = tmp_path_factory.mktemp("reach") / "demos"
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (4,), "names": ["x", "y", "vx", "vy"]},
        OBS_ENV_STATE: {"dtype": "float32", "shape": (2,), "names": ["goal_x", "goal_y"]},
        ACTION: {"dtype": "float32", "shape": (2,), "names": ["vx", "vy"]},
    }
    dataset = LeRobotDataset.create("local/reach", fps=10, features=features, root=root, use_videos=False)
    env, solved = ReachGoalEnv(), 0
    for seed in range(40):
        obs, _ = env.reset(seed=seed)
        for _ in range(env.episode_length):
            action = expert_action(obs)
            dataset.add_frame(
                {OBS_STATE: obs["agent_pos"].astype(np.float32), OBS_ENV_STATE: obs["environment_state"].astype(
                    np.float32), ACTION: action, "task": "reach the goal"}
            )  # fmt: skip
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        solved += info["is_success"]
        dataset.save_episode()
    dataset.finalize()
    assert solved == 40  # the scripted expert solves every episode
    return root


@pytest.mark.slow
def test_state_plus_environment_state_trains_and_evaluates_on_a_user_env_plugin(reach_dataset, tmp_path):
    from lerobot_safari import SafariPolicy

    # 400 steps (LeRobot's dataloader costs ~0.8 s a step here): the policy solves 10 of 10 (measured), the
    # assertion asks for 5
    model = train(reach_dataset, "local/reach", tmp_path / "train", 400, "--dataset.eval_split=0.1")
    policy = SafariPolicy.from_pretrained(model)
    # s = [observation.state, observation.environment_state]: the goal is part of the state.
    assert policy.config.state_layout == [(OBS_STATE, 4), (OBS_ENV_STATE, 2)] and policy.config.state_dim == 6
    run("safari-calibrate", f"--policy_path={model}", cwd=tmp_path)
    assert SafariPolicy.from_pretrained(model).is_calibrated
    out = tmp_path / "eval"
    run(
        "lerobot-eval", f"--policy.path={model}", "--env.type=user_reach_goal",
        "--env.discover_packages_path=safari_reach_plugin", "--eval.n_episodes=10", "--eval.batch_size=10",
        "--policy.device=cpu", f"--output_dir={out}", "--seed=1000", cwd=tmp_path,
    )  # fmt: skip
    info = json.loads((out / "eval_info.json").read_text())
    # Goals are random: a policy blind to environment_state would rarely hit a 3 cm target.
    assert info["overall"]["n_episodes"] == 10 and info["overall"]["pc_success"] >= 50.0, info["overall"]


def so101_like_dataset(root: Path, episodes: int = 6, frames: int = 12) -> Path:
    """SO-101-like recordings: 6-d absolute joint positions as state and action, two 480x640 cameras whose
    images show a blob that moves with the arm (written with LeRobot's writer, PNG frames)."""
    names = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (6,), "names": names},
        ACTION: {"dtype": "float32", "shape": (6,), "names": names},
        "observation.images.front": {"dtype": "image", "shape": (480, 640, 3), "names": ["height", "width", "channels"]},
        "observation.images.wrist": {"dtype": "image", "shape": (480, 640, 3), "names": ["height", "width", "channels"]},
    }  # fmt: skip
    dataset = LeRobotDataset.create("local/so101", fps=30, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    ys, xs = np.mgrid[0:480, 0:640]
    for _ in range(episodes):
        q, target = rng.uniform(-30, 30, 6), rng.uniform(-30, 30, 6)
        for _ in range(frames):
            action = q + 0.3 * (target - q)
            cams = {}
            for cam, (a, b) in {"front": (0, 1), "wrist": (2, 3)}.items():
                cy, cx = 240 + 4 * q[a], 320 + 5 * q[b]
                blob = ((ys - cy) ** 2 + (xs - cx) ** 2 < 60**2)[..., None]
                cams[f"observation.images.{cam}"] = np.where(blob, [220, 40, 40], [90, 90, 90]).astype(
                    np.uint8
                )
            dataset.add_frame(
                {OBS_STATE: q.astype(np.float32), ACTION: action.astype(np.float32), "task": "move", **cams}
            )
            q = action
        dataset.save_episode()
    dataset.finalize()
    return root


@pytest.mark.slow
def test_so101_like_two_480x640_cameras_and_absolute_joints(tmp_path):
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_safari import SafariPolicy
    from lerobot_safari.vision import SafariConvAutoencoder

    data = so101_like_dataset(tmp_path / "so101")
    # A camera policy without an encoder is refused with what to do.
    proc = subprocess.run(
        [str(BIN / "lerobot-train"), "--policy.type=safari", "--dataset.repo_id=local/so101", f"--dataset.root={data}",
         f"--output_dir={tmp_path / 'no_encoder'}", "--steps=1", "--policy.device=cpu", "--policy.push_to_hub=false"],
        cwd=tmp_path, env=ENV, capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode != 0 and "safari-train-encoder --dataset.repo_id" in proc.stderr + proc.stdout
    # The encoder from the dataset's own frames: artifact, held-out error, grid.
    enc = tmp_path / "encoder"
    run(
        "safari-train-encoder", "--dataset.repo_id=local/so101", f"--dataset.root={data}", f"--output_dir={enc}",
        "--steps=150", "--num_frames=100", cwd=tmp_path,
    )  # fmt: skip
    summary = json.loads((enc / "training_summary.json").read_text())
    assert summary["source"]["camera_keys"] == ["observation.images.front", "observation.images.wrist"]
    assert summary["source"]["heldout_episodes"] == [5] and summary["heldout_frames"] > 0
    assert (
        summary["heldout_mse"] < summary["heldout_mse_of_mean_frame"]
    )  # it learned something about the frames
    assert (enc / "reconstructions.png").stat().st_size > 0 and "Held-out reconstruction MSE" in (
        enc / "README.md"
    ).read_text()
    from lerobot_safari.cli.train_encoder import ARTIFACT_FILES

    assert sorted(p.name for p in enc.iterdir()) == sorted(ARTIFACT_FILES)  # exactly what push_to_hub uploads
    assert SafariConvAutoencoder.load(enc).image_size == 32  # loads offline from the folder alone
    # lerobot-train on the 480x640 frames (decoding them dominates: few steps): the preprocessor resizes them
    # for the shared encoder.
    model = train(
        data, "local/so101", tmp_path / "train", 10, f"--policy.vision_encoder_path={enc}",
        "--policy.safe_action=hold", "--policy.beta=0", batch_size=8,
    )  # fmt: skip
    policy = SafariPolicy.from_pretrained(model).eval()
    assert policy.config.state_layout == [
        ("observation.images.front", 16), ("observation.images.wrist", 16), (OBS_STATE, 6),
    ]  # fmt: skip
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model))
    dataset = LeRobotDataset("local/so101", root=data)
    item = dataset[3]
    batch = pre({k: item[k] for k in policy.config.input_features})
    assert batch["observation.images.front"].shape == (1, 3, 32, 32)
    action = post(policy.select_action(batch))
    assert action.shape == (1, 6) and torch.isfinite(action).all()
    # The cameras matter: a different frame gives a different state code.
    other = pre(
        {
            **{k: item[k] for k in policy.config.input_features},
            "observation.images.front": dataset[40]["observation.images.front"],
        }
    )
    assert not torch.allclose(policy.policy_state(batch), policy.policy_state(other))
    # A stop holds the current joint positions (absolute-position actions).
    hold = post(policy.safe_action(policy.policy_state(batch)))
    assert torch.allclose(hold, item[OBS_STATE][None], atol=1e-3)
