"""The folder a SAFARI policy is shared as, and its upload to the Hugging Face Hub.

The folder holds config.json, model.safetensors (weights and calibration buffers), both processor
pipelines and a model card: everything `SafariPolicy.from_pretrained` and `lerobot-eval --policy.path`
need, so the calibrated thresholds travel with the model.
"""

from pathlib import Path
from tempfile import TemporaryDirectory

from lerobot_safari.modeling_safari import SafariPolicy

HUB_ALLOW_PATTERNS = ["*.safetensors", "*.json", "*.md"]


def write_policy_folder(
    policy: SafariPolicy, preprocessor, postprocessor, folder: Path, dataset_repo_id: str | None = None
) -> Path:
    """Write the policy, its processors and a model card to `folder` (the exact upload content)."""
    folder = Path(folder)
    policy.save_pretrained(folder)
    preprocessor.save_pretrained(folder)
    postprocessor.save_pretrained(folder)
    (folder / "README.md").write_text(model_card(policy, dataset_repo_id))
    return folder


def model_card(policy: SafariPolicy, dataset_repo_id: str | None) -> str:
    """A short model card: what the policy is, its data and its calibration."""
    calibration = (
        f"err_train = {float(policy.err_train):.4g}; query threshold u > {policy.query_threshold:.4g}; "
        f"failure threshold u > {policy.failure_threshold:.4g}"
        if policy.is_calibrated
        else "not calibrated (run safari-calibrate before gating or failure prediction)"
    )
    tags = ["lerobot", "robotics", "safari", *(policy.config.tags or [])]
    header = "\n".join(["---", "library_name: lerobot", "tags:", *[f"- {t}" for t in tags], "---"])
    return (
        f"{header}\n\n# SAFARI policy\n\nBehaviour cloning with imagined-rollout uncertainty, hybrid MPC "
        f"acting (beta = {policy.config.beta}) and failure prediction, as a LeRobot policy "
        f"(`--policy.type=safari`, package `lerobot_policy_safari`).\n\n"
        f"- Dataset: `{dataset_repo_id or 'unknown'}`\n- Calibration: {calibration}\n"
    )


def push_policy_to_hub(
    policy: SafariPolicy,
    preprocessor,
    postprocessor,
    repo_id: str,
    private: bool | None = None,
    dataset_repo_id: str | None = None,
) -> str:
    """Create `repo_id` on the Hub if needed and upload the policy folder in one commit; returns its URL."""
    from huggingface_hub import HfApi

    api = HfApi()
    repo_id = api.create_repo(repo_id=repo_id, private=private, exist_ok=True).repo_id
    with TemporaryDirectory(ignore_cleanup_errors=True) as tmp:
        folder = write_policy_folder(
            policy, preprocessor, postprocessor, Path(tmp) / "policy", dataset_repo_id
        )
        info = api.upload_folder(
            repo_id=repo_id,
            repo_type="model",
            folder_path=folder,
            commit_message="Upload calibrated SAFARI policy",
            allow_patterns=HUB_ALLOW_PATTERNS,
        )
    return info.commit_url
