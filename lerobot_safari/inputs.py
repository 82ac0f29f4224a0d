"""The one check of a policy input, shared by the processor step (`safari_input_check`) and the policy.

A bad observation (a missing key, a wrong type, shape or dtype, NaN/inf, an empty batch) becomes a ValueError
that names the key and what was expected, before anything is computed on it.
"""

import torch
from torch import Tensor


def check_input(batch: dict, key: str, shape: tuple[int, ...], visual: bool = False) -> Tensor:
    """batch[key] checked: a tensor (B, ..., *shape) of finite floats (uint8 accepted for camera frames).

    visual: a camera frame of any size, (B, ..., 3, H, W) (the resize step brings it to the encoder's size).
    Returns the tensor unchanged; raises a ValueError naming the key and what was expected.
    """
    expected = f"(B, {', '.join(map(str, shape))})"
    if not isinstance(batch, dict) or key not in batch:
        have = (
            sorted(k for k in batch if isinstance(k, str))
            if isinstance(batch, dict)
            else type(batch).__name__
        )
        raise ValueError(f"observation lacks '{key}' (expected a tensor of shape {expected}); it has {have}")
    value = batch[key]
    if not isinstance(value, Tensor):
        raise ValueError(f"'{key}' must be a torch.Tensor of shape {expected}, got {type(value).__name__}")
    if not (value.is_floating_point() or (visual and value.dtype == torch.uint8)):
        raise ValueError(f"'{key}' must be a floating-point tensor {expected}, got dtype {value.dtype}")
    if visual:
        if value.dim() < 4 or value.shape[-3] != 3:
            raise ValueError(f"'{key}' must be RGB frames of shape (B, 3, H, W), got {tuple(value.shape)}")
    elif value.dim() < len(shape) + 1 or tuple(value.shape[-len(shape) :]) != tuple(shape):
        raise ValueError(f"'{key}' must have shape {expected}, got {tuple(value.shape)}")
    if value.shape[0] == 0:
        raise ValueError(f"'{key}' is an empty batch (shape {tuple(value.shape)}); need B >= 1")
    if value.is_floating_point():
        check_finite(value, key)
    return value


def check_finite(tensor: Tensor, key: str) -> None:
    """Raise a ValueError naming the feature and the batch rows that hold NaN or inf."""
    finite = tensor.isfinite()
    if not finite.all():
        bad = ~finite.reshape(tensor.shape[0], -1).all(dim=1) if tensor.dim() > 1 else ~finite
        rows = bad.nonzero().flatten().tolist()
        raise ValueError(
            f"'{key}' contains NaN or inf (batch rows {rows}); refusing to act on a corrupt observation"
        )
