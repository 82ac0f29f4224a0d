"""Each of the other three tasks through the real CLIs: safari-record -> (safari-train-encoder) -> lerobot-train ->
safari-calibrate -> lerobot-eval (its own file, so that the test workers share the CLI tests evenly)."""

import json

import pytest

from tests.test_cli import run

ENCODER_ARGS = ["--num_frames=200", "--steps=30", "--batch_size=16"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "env_type", ["safari_fetch_stack", "safari_sawyer_nut_peg", "safari_sawyer_push_vision"]
)
def test_record_train_eval_on_each_new_env_type(tmp_path, env_type):
    data, train_dir, out = tmp_path / "demos", tmp_path / "train", tmp_path / "eval"
    run(
        "safari-record",
        f"--env.type={env_type}",
        "--dataset.repo_id=local/demos",
        f"--dataset.root={data}",
        "--dataset.num_episodes=3",
        "--mode=dart",
        cwd=tmp_path,
    )
    extra = []
    if env_type == "safari_sawyer_push_vision":
        run(
            "safari-train-encoder",
            f"--env.type={env_type}",
            f"--output_dir={tmp_path / 'enc'}",
            *ENCODER_ARGS,
            cwd=tmp_path,
        )
        extra = [f"--policy.vision_encoder_path={tmp_path / 'enc'}"]
    run(
        "lerobot-train",
        "--policy.type=safari",
        *extra,
        "--dataset.repo_id=local/demos",
        f"--dataset.root={data}",
        "--dataset.eval_split=0.34",
        f"--output_dir={train_dir}",
        "--steps=10",
        "--batch_size=8",
        "--save_freq=10",
        "--num_workers=0",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        cwd=tmp_path,
    )
    model = train_dir / "checkpoints" / "last" / "pretrained_model"
    run("safari-calibrate", f"--policy_path={model}", cwd=tmp_path)
    run(
        "lerobot-eval",
        f"--policy.path={model}",
        f"--env.type={env_type}",
        "--env.episode_length=15",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--policy.device=cpu",
        f"--output_dir={out}",
        cwd=tmp_path,
    )
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    assert len(list((out / "videos").rglob("*.mp4"))) == 2
