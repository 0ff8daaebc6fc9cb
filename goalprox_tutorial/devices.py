"""Where a run's networks and updates live (``TrainConfig.device``); the environments always step on the CPU.

- ``resolve_device``: the ``torch.device`` of a setting ("cpu", "auto": CUDA where there is one, "cuda");
- ``device_of``: where a policy acts (its parameters', or its ``device`` attribute), so a rollout or an
  evaluation moves each step's batch of observations there once and its actions back once;
- ``on_cpu``: state dicts as checkpoints store them, loadable on a machine without a GPU.

On the CPU every move is a no-op (``Tensor.to`` returns the tensor itself), so ``"cpu"`` and ``"auto"``
on a machine without CUDA give the numbers of the package before devices existed, bit for bit.
"""

from __future__ import annotations

from typing import Any

import torch

from goalprox_tutorial.config import DEVICES


def resolve_device(name: str) -> torch.device:
    """The ``torch.device`` of ``TrainConfig.device`` ``name``: "cuda" where CUDA is asked for, or
    "auto" finds it; else the CPU. "cuda" on a machine without CUDA is a ``ValueError``."""
    if name not in DEVICES:
        raise ValueError(f"unknown device {name!r}; expected one of {list(DEVICES)}")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            f"device 'cuda' was asked for, but torch {torch.__version__} finds no CUDA device (built with CUDA "
            f"{torch.version.cuda}); use --device cpu, or --device auto to take CUDA only where there is one"
        )
    return torch.device("cuda" if name != "cpu" and torch.cuda.is_available() else "cpu")


def device_of(policy: Any) -> torch.device:
    """Where ``policy`` acts: the device of its first parameter or buffer (a module), else its
    ``device`` attribute, else the CPU."""
    if isinstance(policy, torch.nn.Module):
        tensor = next(iter([*policy.parameters(), *policy.buffers()]), None)
        return torch.device("cpu") if tensor is None else tensor.device
    return torch.device(getattr(policy, "device", "cpu"))


def on_cpu(value: Any) -> Any:
    """``value`` (nested dicts and lists of tensors and plain values) with every tensor on the CPU: the
    value itself where all of them are there already (the same bytes when saved), else a copy of the same
    types (a state dict keeps its ``_metadata``)."""
    if isinstance(value, torch.Tensor):
        return value.cpu()
    if isinstance(value, dict):
        moved = {key: on_cpu(item) for key, item in value.items()}
        if all(moved[key] is item for key, item in value.items()):
            return value
        copied = type(value)(moved)
        if hasattr(value, "_metadata"):
            copied._metadata = value._metadata
        return copied
    if isinstance(value, (list, tuple)):
        items = [on_cpu(item) for item in value]
        return value if all(a is b for a, b in zip(items, value)) else type(value)(items)
    return value
