"""safari-train against lerobot-train on the same flags: the same output folder, the same weights (seed and data
order agree), resumable by `lerobot-train --resume=true`, and lerobot-train's features it leaves out refused."""

import json
import subprocess

import pytest
import torch
from safetensors.torch import load_file

from tests.conftest import REPO_ID
from tests.test_cli import BIN, ENV


def train(cli: str, out, *args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / cli), *args, f"--output_dir={out}"], cwd=cwd, env=ENV, capture_output=True,
                          text=True)  # fmt: skip


def weights(out, step: str = "last") -> dict:
    return load_file(out / "checkpoints" / step / "pretrained_model" / "model.safetensors")


def tree(out) -> list[str]:
    return sorted(str(p.relative_to(out)) for p in out.rglob("*"))


@pytest.mark.slow
def test_safari_train_writes_lerobot_trains_folder_and_weights_and_lerobot_train_resumes_it(
    demo_root, tmp_path
):
    flags = (f"--dataset.repo_id={REPO_ID}", f"--dataset.root={demo_root}", "--policy.type=safari", "--steps=24",
             "--batch_size=32", "--save_freq=12", "--num_workers=0", "--seed=5", "--policy.device=cpu",
             "--policy.push_to_hub=false")  # fmt: skip
    runs = {}
    for cli in ("lerobot-train", "safari-train"):
        proc = train(cli, tmp_path / cli, *flags, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-4000:]
        runs[cli] = tmp_path / cli
    fast, slow = runs["safari-train"], runs["lerobot-train"]
    assert tree(fast) == tree(
        slow
    ) and "checkpoints/000012/training_state/optimizer_state.safetensors" in tree(fast)
    configs = [json.loads((out / "checkpoints/last/pretrained_model/train_config.json").read_text()) for out in
               (fast, slow)]  # fmt: skip
    assert {k: v for k, v in configs[0].items() if k != "output_dir"} == {
        k: v for k, v in configs[1].items() if k != "output_dir"
    }
    for step in ("000012", "last"):
        a, b = weights(fast, step), weights(slow, step)
        assert a.keys() == b.keys()
        for key in a:  # bit for bit (an uncalibrated policy's NaN levels equal too)
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True, msg=f"{key} at {step}")
    # a different seed trains other weights: the equality above is not a property of any two runs
    other = train("safari-train", tmp_path / "other", *flags[:-3], "--seed=6", *flags[-2:], cwd=tmp_path)
    assert other.returncode == 0, other.stderr[-3000:]
    assert any(
        (weights(tmp_path / "other")[k] - weights(fast)[k]).abs().nan_to_num().max() > 0
        for k in weights(fast)
    )
    # LeRobot's own resume continues the front door's run
    resumed = subprocess.run(
        [str(BIN / "lerobot-train"), f"--config_path={fast}/checkpoints/last/pretrained_model/train_config.json",
         "--resume=true", "--steps=36", "--save_freq=36"], cwd=tmp_path, env=ENV, capture_output=True, text=True,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr[-4000:]
    state = json.loads((fast / "checkpoints/last/training_state/training_step.json").read_text())
    assert state["step"] == 36 and (fast / "checkpoints/000036/pretrained_model/model.safetensors").is_file()


def test_safari_train_refuses_what_it_leaves_to_lerobot_train(demo_root, tmp_path):
    proc = train("safari-train", tmp_path / "out", f"--dataset.repo_id={REPO_ID}", f"--dataset.root={demo_root}",
                 "--policy.type=safari", "--policy.device=cpu", "--policy.push_to_hub=false", "--wandb.enable=true",
                 cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1] == (
        "safari-train: error: safari-train does not do --wandb.enable=true: run lerobot-train with the same flags"
    )
