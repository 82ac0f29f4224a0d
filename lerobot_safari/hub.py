"""The folder a SAFARI policy is shared as, and its upload to the Hugging Face Hub.

The folder holds config.json, model.safetensors (weights and calibration buffers), both processor
pipelines and a model card: everything `SafariPolicy.from_pretrained` and `lerobot-eval --policy.path`
need, so the calibrated thresholds travel with the model.
"""

from pathlib import Path
from tempfile import TemporaryDirectory

from lerobot_safari.modeling_safari import SafariPolicy

HUB_ALLOW_PATTERNS = ["*.safetensors", "*.json", "*.md"]
DATASET_LICENSE = "apache-2.0"  # LeRobotDataset.push_to_hub's default


def write_policy_folder(
    policy: SafariPolicy,
    preprocessor,
    postprocessor,
    folder: Path,
    dataset_repo_id: str | None = None,
    training: dict | None = None,
    results: dict | None = None,
) -> Path:
    """Write the policy, its processors and a model card to `folder` (the exact upload content)."""
    folder = Path(folder)
    policy.save_pretrained(folder)
    preprocessor.save_pretrained(folder)
    postprocessor.save_pretrained(folder)
    (folder / "README.md").write_text(model_card(policy, dataset_repo_id, training, results))
    return folder


def model_card(
    policy: SafariPolicy,
    dataset_repo_id: str | None,
    training: dict | None = None,
    results: dict | None = None,
) -> str:
    """The model card: what the policy is, its training data, its calibration and what was measured with it.

    Args:
        training: e.g. {"train_episodes": 18, "heldout_episodes": [18, 19]} (what it was trained and
            calibrated on).
        results: measured results to state, e.g. lerobot-eval's eval_info.json "overall" dict
            ({"pc_success": ..., "n_episodes": ...}) under any name: {"lerobot-eval, 50 episodes": {...}}.
    """
    c = policy.config
    if policy.is_calibrated:
        q = policy.heldout_u_quantiles
        levels = len(q) - 1
        quantiles = ", ".join(f"q{int(100 * f)} {float(q[round(f * levels)]):.4g}" for f in (0.5, 0.9, 0.99))
        calibration = [
            f"- Reference: `{c.threshold_reference}`"
            + (f" (q{100 * c.heldout_quantile:g} of u on held-out episodes)" if c.threshold_reference == "heldout_quantile" else ""),
            f"- Ask for help (query) when u > {policy.query_threshold:.4g} (u_thr = {c.u_thr} x reference)",
            f"- Predict a failure when u > {policy.failure_threshold:.4g} ("
            + ("the conformal stop from validation rollouts" if policy.judge.failure_rule == "conformal"
               else f"failure_factor = {c.failure_factor} x reference") + ")",
            f"- err_train = {float(policy.err_train):.4g}; held-out u quantiles: {quantiles}",
        ]  # fmt: skip
    else:
        calibration = ["- Not calibrated: run safari-calibrate before gating or failure prediction."]
    layout = ", ".join(f"`{k}` ({w})" for k, w in c.state_layout)
    data = [
        f"- Dataset: `{dataset_repo_id or 'unknown'}`",
        f"- State s = [{layout}], action {c.action_dim}-d",
    ]
    for key, value in (training or {}).items():
        data.append(f"- {key.replace('_', ' ')}: {value}")
    if c.image_keys:
        data.append(
            f"- Cameras resized to {c.vision_image_size}x{c.vision_image_size}, one frozen shared encoder"
        )
    measured = [f"- {name}: {value}" for name, value in (results or {}).items()] or [
        "- Not stated here: evaluate with lerobot-eval and pass --results_path to safari-calibrate to record it."
    ]
    acting = (
        f"beta = {c.beta} ({c.planner} {c.planner_mode} planner, {c.planner_objective} objective, horizon "
        f"{c.plan_horizon}); imagination horizon T = {c.imagination_horizon}; stop_on_failure = "
        f"{c.stop_on_failure} (safe action: {c.safe_action})"
    )
    tags = ["lerobot", "robotics", "safari", *(c.tags or [])]
    header = "\n".join(["---", "library_name: lerobot", "tags:", *[f"- {t}" for t in tags], "---"])
    return "\n".join(
        [
            header, "", "# SAFARI policy", "",
            "Behaviour cloning with imagined-rollout uncertainty, hybrid MPC acting and failure prediction, as a "
            "LeRobot policy (`--policy.type=safari`, package `lerobot_policy_safari`).", "",
            "## Training data", *data, "", "## Calibration", *calibration, "", "## Acting", f"- {acting}", "",
            "## Measured results", *measured, "",
        ]
    )  # fmt: skip


def dataset_description(mode: str, details: dict) -> str:
    """How a dataset's episodes were recorded, for its Hub card (`dataset_description` of LeRobot's template)."""
    how = {
        "passive": "Expert demonstrations, each from a fresh task instance (passive learning).",
        "dart": "Expert demonstrations recorded with DART noise on the executed action; the stored action is the "
        "clean expert action.",
        "active": "Robot-requested demonstrations (SAFARI active learning): in every episode SAFARI's policy "
        "acted while a gate watched its uncertainty; when the gate fired, the expert took over from that state "
        "and finished the task. Only the expert-controlled frames are stored here, so that training on this "
        "dataset trains on expert actions only; the full episodes (policy and expert frames, with per-frame "
        "`intervention` and `uncertainty` columns) are a separate dataset.",
    }[mode]
    lines = [f"Recorded with `safari-record --mode={mode}` (lerobot_safari).", "", how, ""]
    lines += [f"- {k.replace('_', ' ')}: {v}" for k, v in details.items()]
    return "\n".join(lines)


def write_dataset_card(dataset, description: str, tags: list[str] | None = None) -> Path:
    """Write the card that `push_dataset` uploads (LeRobot's template, the same arguments) to the dataset's
    folder as README.md, so the exact card can be read before uploading."""
    from lerobot.datasets.utils import create_lerobot_dataset_card

    card = create_lerobot_dataset_card(
        tags=tags, dataset_info=dataset.meta.info, license=DATASET_LICENSE, repo_id=dataset.repo_id,
        dataset_description=description,
    )  # fmt: skip
    path = Path(dataset.root) / "README.md"
    card.save(str(path))
    return path


def push_dataset(dataset, description: str, tags: list[str] | None = None, private: bool = False) -> None:
    """LeRobotDataset.push_to_hub with our card text (the card written by `write_dataset_card`)."""
    dataset.push_to_hub(tags=tags, private=private, license=DATASET_LICENSE, dataset_description=description)


def upload_folder(
    folder: Path, repo_id: str, message: str, patterns: list[str], private: bool | None = None
) -> str:
    """Create the model repository `repo_id` on the Hub if needed and upload the files of `folder` that match
    `patterns` in one commit; returns the commit URL."""
    from huggingface_hub import HfApi

    api = HfApi()
    repo_id = api.create_repo(repo_id=repo_id, private=private, exist_ok=True).repo_id
    info = api.upload_folder(
        repo_id=repo_id,
        repo_type="model",
        folder_path=folder,
        commit_message=message,
        allow_patterns=patterns,
    )
    return info.commit_url


def push_policy_to_hub(
    policy: SafariPolicy,
    preprocessor,
    postprocessor,
    repo_id: str,
    private: bool | None = None,
    dataset_repo_id: str | None = None,
    training: dict | None = None,
    results: dict | None = None,
) -> str:
    """Upload the policy folder (`write_policy_folder`) to `repo_id` in one commit; returns its URL."""
    with TemporaryDirectory(ignore_cleanup_errors=True) as tmp:
        folder = write_policy_folder(
            policy, preprocessor, postprocessor, Path(tmp) / "policy", dataset_repo_id, training, results
        )
        return upload_folder(folder, repo_id, "Upload calibrated SAFARI policy", HUB_ALLOW_PATTERNS, private)
