"""Hardened checkpoint loading: safetensors only, strict, digest-checked, corruption told from "not set yet".

A SAFARI checkpoint holds, next to the network weights, buffers whose NaN is the policy's own "not set yet"
marker: calibration (err_train, held-out u quantiles, the conformal stop, whose inf means "never stop") and
the raw <-> normalized maps of a policy built before it saw dataset statistics. A marker is a buffer that is
NaN in every entry; anything else non-finite (a NaN among other values, an inf in a weight or a normalization
map) is corruption.
"""

import hashlib
import json
from pathlib import Path

import torch
from torch import Tensor, nn

WEIGHTS_DIGEST = "model.safetensors.sha256.json"  # written next to the weights by save_pretrained
# Buffers newer than some saved checkpoints: loaded as "not set yet" when absent.
OPTIONAL_TENSORS = ("conformal_stop_u",)
CALIBRATION_TENSORS = ("err_train", "heldout_u_quantiles", "conformal_stop_u")
NORMALIZATION_TENSORS = ("action_shift", "action_scale", "state_shift", "state_scale")


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_digest(weights: Path) -> None:
    """Store the SHA-256 of the weights file next to it, so that a file changed after saving is refused."""
    weights.with_name(WEIGHTS_DIGEST).write_text(json.dumps({"sha256": file_sha256(weights)}))


def is_unset(value: Tensor) -> bool:
    """True for the "not set yet" marker: NaN in every entry."""
    return bool(value.isnan().all())


def corrupt(key: str, value: Tensor) -> bool:
    """Whether a stored tensor's non-finite entries are corruption rather than the policy's own markers."""
    if not value.is_floating_point() or bool(value.isfinite().all()):
        return False
    if key in CALIBRATION_TENSORS:  # inf is a level (the conformal stop's "never stop"); NaN must be whole
        return bool(value.isnan().any()) and not is_unset(value)
    if key in NORMALIZATION_TENSORS:  # built without dataset statistics: all NaN
        return not is_unset(value)
    return True


def load_checked_state(model: nn.Module, model_file: str) -> dict[str, Tensor]:
    """The state dict of `model_file`, refused with a clear ValueError when it was changed after saving, is
    unreadable, misses or adds tensors, has other shapes, or holds corrupt values."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    digest = Path(model_file).with_name(WEIGHTS_DIGEST)
    if digest.is_file() and json.loads(digest.read_text())["sha256"] != file_sha256(Path(model_file)):
        raise ValueError(
            f"{model_file} was changed after it was saved (its SHA-256 differs from {digest.name}): "
            "refusing weights that may be truncated or tampered with"
        )
    try:
        state = load_file(model_file, device="cpu")
    except (SafetensorError, OSError, ValueError) as e:
        raise ValueError(
            f"{model_file} is not a readable safetensors file (truncated or corrupt?): {e}"
        ) from e
    expected = model.state_dict()
    for key in OPTIONAL_TENSORS:  # absent from checkpoints saved before it existed: not set yet
        if key in expected and key not in state:
            state[key] = torch.full_like(expected[key], float("nan"))
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise ValueError(
            f"{model_file} does not match this SAFARI config: missing tensors {missing[:5]}, unexpected "
            f"{unexpected[:5]} (was it saved by another policy or with other network sizes?)"
        )
    for key, value in state.items():
        if tuple(value.shape) != tuple(expected[key].shape):
            raise ValueError(
                f"{model_file}: tensor '{key}' has shape {tuple(value.shape)}, the config expects "
                f"{tuple(expected[key].shape)} (network sizes in config.json do not match the weights)"
            )
        if corrupt(key, value):
            raise ValueError(f"{model_file}: tensor '{key}' holds NaN or inf (a corrupt or tampered file)")
    return state
