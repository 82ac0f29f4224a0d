"""The SAFARI bundle: what one training round of the active phase produces, and its checkpoints.

The bundle is the judge (and the default actor) with its processors, plus the members of the ensemble gate.
Checkpoints are written atomically and named by the number of demos they were trained on.
"""

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_safari.calibration import level
from lerobot_safari.configuration_safari import SafariConfig
from lerobot_safari.judge import ensemble_disagreement
from lerobot_safari.modeling_safari import SafariPolicy
from lerobot_safari.training import load_frames, train_and_calibrate


@dataclass
class SafariBundle:
    """What one training round produces: the judge (and default actor) and, for the ensemble gate, members."""

    policy: SafariPolicy
    preprocessor: object
    postprocessor: object
    ensemble: list = field(default_factory=list)
    ensemble_threshold: float = float("nan")
    # u per step (`calibration.per_step_reference`; active.step_reference_window), or None, and where it came
    # from: "heldout" (the held-out demos), "policy" (the policy's own successful sim episodes) or "given"
    # (handed in with the judge, e.g. a foreign actor's own successful validation rollouts; kept as given).
    step_reference: list[float] | None = None
    step_reference_source: str | None = None


STEP_REFERENCE_FILE = "step_reference.json"


def checkpoint_dir(output_dir: Path, n_demos: int) -> Path:
    return output_dir / "checkpoints" / f"demos_{n_demos:04d}"


def save_bundle(bundle: SafariBundle, folder: Path) -> None:
    """Write the policy (and ensemble) atomically: a crash leaves either the whole folder or none."""
    tmp = folder.with_name(folder.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    for i, member in enumerate([bundle.policy, *bundle.ensemble]):
        sub = tmp / ("pretrained_model" if i == 0 else f"ensemble_{i - 1}")
        member.save_pretrained(sub)
        bundle.preprocessor.save_pretrained(sub)
        bundle.postprocessor.save_pretrained(sub)
    (tmp / "ensemble.json").write_text(json.dumps({"threshold": bundle.ensemble_threshold}))
    if bundle.step_reference is not None:
        kept = {"source": bundle.step_reference_source, "u": bundle.step_reference}
        (tmp / STEP_REFERENCE_FILE).write_text(json.dumps(kept))
    folder.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, folder)


def load_bundle(folder: Path) -> SafariBundle:
    from lerobot.policies.factory import make_pre_post_processors

    def load(sub: Path):
        policy = SafariPolicy.from_pretrained(sub)
        pre, post = make_pre_post_processors(policy.config, pretrained_path=str(sub))
        return policy, pre, post

    policy, pre, post = load(folder / "pretrained_model")
    members = sorted(folder.glob("ensemble_*"), key=lambda p: int(p.name.split("_")[1]))
    ensemble = [load(m)[0] for m in members]
    threshold = json.loads((folder / "ensemble.json").read_text())["threshold"] if ensemble else float("nan")
    reference = folder / STEP_REFERENCE_FILE
    steps, source = None, None
    if reference.exists():
        kept = json.loads(reference.read_text())
        # a bare list: a checkpoint from before the policy's own reference existed (the held-out demos')
        steps, source = (kept, "heldout") if isinstance(kept, list) else (kept["u"], kept["source"])
    return SafariBundle(policy.eval(), pre, post, [m.eval() for m in ensemble], threshold, steps, source)


def load_bundle_from_policy_path(path, config: SafariConfig | None = None) -> SafariBundle:
    """A trained SAFARI policy folder (`pretrained_model`, as lerobot-train and safari-calibrate write it)
    as the first judge and actor, with `config` (its config.json plus --policy.* overrides); it must be
    calibrated."""
    from lerobot.policies.factory import make_pre_post_processors

    policy = SafariPolicy.from_pretrained(path, config=config).eval()
    policy.require_calibration("gate an active episode")
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(path))
    return SafariBundle(policy, pre, post)


def train_bundle(
    config: SafariConfig,
    active,
    repo_id: str,
    root: Path,
    train_eps: list[int],
    heldout_eps: list[int],
    seed: int,
    instance_std: dict | None = None,
) -> SafariBundle:
    """Train and calibrate the SAFARI judge (and, for the ensemble gate, its members) on the current demos
    (`active`: the phase's ActiveConfig: gate, train_steps, batch_size, ensemble_size, scale_dims;
    `instance_std`: the spread of each state dim over the task instances the robot looked at)."""
    scales = {"instance_std": instance_std, "instance_dims": active.scale_dims}
    trained = train_and_calibrate(
        config,
        repo_id,
        root,
        train_eps,
        heldout_eps,
        active.train_steps,
        active.batch_size,
        seed=seed,
        **scales,
    )
    bundle = SafariBundle(trained.policy, trained.preprocessor, trained.postprocessor)
    if active.gate == "ensemble":
        members = [trained.policy] + [
            train_and_calibrate(
                config,
                repo_id,
                root,
                train_eps,
                heldout_eps,
                active.train_steps,
                active.batch_size,
                seed=seed + k,
                **scales,
            ).policy
            for k in range(1, active.ensemble_size)
        ]
        heldout = load_frames(repo_id, root, heldout_eps, config, trained.preprocessor)
        with torch.no_grad():
            disagreement = ensemble_disagreement(members, heldout)
        quantile = torch.quantile(disagreement.double(), config.heldout_quantile).item()
        bundle.ensemble, bundle.ensemble_threshold = members[1:], level(config.u_thr, quantile)
    return bundle


def heldout_frame_u(
    bundle: SafariBundle, repo_id: str, root: Path, heldout_eps: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """u and the step of every held-out frame that `calibrate_policy` keeps: the judge's held-out sample."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_safari.calibration import in_scale_frames

    policy = bundle.policy
    frames = load_frames(repo_id, root, heldout_eps, policy.config, bundle.preprocessor)
    with torch.no_grad():
        states = policy.policy_state(frames)
        u = policy.imagined_uncertainty(states)
    steps = np.asarray(LeRobotDataset(repo_id, root=root, episodes=heldout_eps).hf_dataset["frame_index"])
    keep = in_scale_frames(states, policy.config.calibration_outlier_std).numpy()
    keep = keep if keep.any() else np.ones_like(keep)
    return u.numpy()[keep], steps.ravel()[keep]


def step_reference(
    bundle: SafariBundle, repo_id: str, root: Path, heldout_eps: list[int], window: int
) -> list[float]:
    """u per step of the held-out demos, pooled over +-window steps (the frames `calibrate_policy` keeps)."""
    from lerobot_safari.calibration import per_step_reference

    u, steps = heldout_frame_u(bundle, repo_id, root, heldout_eps)
    return per_step_reference(u, steps, window, bundle.policy.config.heldout_quantile).tolist()
