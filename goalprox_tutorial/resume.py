"""Resuming an interrupted run where it stopped, to the same numbers as a run that was never stopped.

``train`` writes ``resume.pt`` (atomically) after every evaluation (so do the trainers of
GoalGAIL, DDPG + HER and SQIL): the update it reached, the
metric rows, the wall time so far, torch's global random state, and the learning state of the
learner -- the batched environments and the observation to continue from, the policy and its
optimiser, the reward source (networks, optimisers, agent-state buffers, random generators) and
the return normaliser. Rerunning the same ``train`` command (or the sweep) on that directory
rebuilds the learner from ``config.json`` and loads that state into it; the rest of the run is
bit-for-bit the run that was never stopped (tested). ``final.json`` lists the restarts, and
``resume.pt`` is removed once the run is finished.

The state is taken generically (``capture`` / ``rebuilt``): the attributes of the package's own
objects, walked in order, keeping tensors, numpy arrays (as tensors of their bytes), numbers,
modules (state dicts), optimisers (state dicts), random generators, deques, and the package objects
inside them. Frozen dataclasses (settings, demonstrations) and outside objects (MuJoCo models,
Gymnasium spaces) are fixed by the config and skipped, as are the attributes a class lists in
``RESUME_CONSTANT`` (its copies of the demonstrations). The file is written with ``torch.save`` and
read with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import collections
import dataclasses
import io
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalprox_tutorial.artifacts import atomic_write

RESUME_FILE = "resume.pt"
_SEEN = "__seen__"  # an object already captured through another reference


def _is_package_object(value: Any) -> bool:
    cls = type(value)
    if not cls.__module__.startswith("goalprox_tutorial") or not hasattr(value, "__dict__"):
        return False
    return not (dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen)


def capture(value: Any, seen: set[int] | None = None) -> Any:
    """The learning state of ``value`` as nested dicts and lists of tensors, bytes and numbers
    (what ``torch.load(weights_only=True)`` reads back), or None for what is not state."""
    seen = set() if seen is None else seen
    if isinstance(value, (torch.nn.Module, torch.optim.Optimizer, torch.Generator)) or _is_package_object(value):
        if id(value) in seen:
            return {_SEEN: True}
        seen.add(id(value))
    if isinstance(value, torch.nn.Module):
        return {"module": value.state_dict()}
    if isinstance(value, torch.optim.Optimizer):
        return {"optimizer": value.state_dict()}
    if isinstance(value, torch.Generator):
        return {"generator": value.get_state()}
    if isinstance(value, torch.Tensor):
        return {"tensor": value.detach().clone()}
    if isinstance(value, np.ndarray):
        raw = torch.from_numpy(np.ascontiguousarray(value).reshape(-1).view(np.uint8).copy())  # any dtype, as bytes
        return {"ndarray": raw, "dtype": value.dtype.str, "shape": list(value.shape)}
    if isinstance(value, (bool, int, float, str, type(None))):
        return {"value": value}
    if isinstance(value, np.generic):
        return {"value": value.item()}
    if isinstance(value, collections.deque):
        return {"deque": [capture(v, seen) for v in value], "maxlen": value.maxlen}
    if isinstance(value, (list, tuple)):
        return {"list": [capture(v, seen) for v in value], "tuple": isinstance(value, tuple)}
    if isinstance(value, dict) and all(isinstance(k, (str, int)) for k in value):
        return {"dict": {k: capture(v, seen) for k, v in value.items()}}
    if _is_package_object(value):
        constant = getattr(type(value), "RESUME_CONSTANT", ())
        return {"object": {k: capture(v, seen) for k, v in vars(value).items() if k not in constant}}
    return None


def rebuilt(state: Any, current: Any) -> Any:
    """The value ``state`` (from ``capture``) describes, loaded into ``current`` where it is a
    module, optimiser, generator or package object (in place), else built anew."""
    if state is None or _SEEN in state:
        return current
    if "module" in state:
        current.load_state_dict(state["module"])
        return current
    if "optimizer" in state:
        current.load_state_dict(state["optimizer"])
        return current
    if "generator" in state:
        current.set_state(state["generator"])
        return current
    if "tensor" in state:
        saved = state["tensor"]
        if isinstance(current, torch.Tensor) and current.shape == saved.shape and current.dtype == saved.dtype:
            with torch.no_grad():  # in place: a tensor an optimiser holds (SAC's log alpha) stays that tensor
                current.copy_(saved)
            return current
        return saved
    if "ndarray" in state:
        return state["ndarray"].numpy().view(np.dtype(state["dtype"])).reshape(state["shape"]).copy()
    if "value" in state:
        return state["value"]
    if "deque" in state:
        old = list(current) if isinstance(current, collections.deque) else []
        items = [rebuilt(s, old[i] if i < len(old) else None) for i, s in enumerate(state["deque"])]
        return collections.deque(items, maxlen=state["maxlen"])
    if "list" in state:
        old = list(current) if isinstance(current, (list, tuple)) else []
        items = [rebuilt(s, old[i] if i < len(old) else None) for i, s in enumerate(state["list"])]
        return tuple(items) if state["tuple"] else items
    if "dict" in state:
        old = current if isinstance(current, dict) else {}
        return {k: rebuilt(s, old.get(k)) for k, s in state["dict"].items()}
    for name, attribute in state["object"].items():  # a package object, filled in place
        if attribute is not None:
            setattr(current, name, rebuilt(attribute, getattr(current, name, None)))
    return current


def save_resume_state(directory: Path, state: dict[str, Any]) -> None:
    """Write ``state`` (a dict of captured and plain values) to ``directory / RESUME_FILE``, atomically."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    atomic_write(directory / RESUME_FILE, buffer.getvalue())


def load_resume_state(directory: Path) -> dict[str, Any] | None:
    """The state in ``directory / RESUME_FILE``, or None if there is none (or it cannot be read: a
    run on a GPU resumes on a GPU; elsewhere it starts over). Tensors load on the device they were saved from."""
    path = directory / RESUME_FILE
    if not path.is_file():
        return None
    try:
        return torch.load(path, weights_only=True)
    except Exception:  # a truncated or foreign file: start the run over
        return None


def save_point(run: Any, learner: Any, update: int) -> None:
    """After the evaluation of ``update`` (a policy update, or a batched step of the trainers
    without PPO): write what resuming ``run`` (``runs.Run``) with ``learner`` (``training.Learner``,
    or a dict of a trainer's parts) from the next one needs."""
    if run.out is None:
        return
    state = {
        "update": update,
        "config_sha256": run.started.get("config_sha256"),
        "commit": run.started.get("commit"),
        "started": capture(run.started),
        "metrics": capture(run.metrics),
        "wall_time_s": run.metrics[-1]["wall_time_s"],
        "torch_rng": torch.get_rng_state(),
        **({"cuda_rng": torch.cuda.get_rng_state_all()} if torch.cuda.is_initialized() else {}),
        "learner": capture(learner),
    }
    save_resume_state(run.out, state)


def resume_point(run: Any, learner: Any) -> int:
    """Load the ``resume.pt`` of ``run``'s directory into ``run`` and ``learner`` (built afresh from
    the same config) and return the update it reached; 0 (nothing loaded) if there is none, or it
    belongs to another config or commit (then the run starts over)."""
    state = None if run.out is None else load_resume_state(run.out)
    if state is None:
        return 0
    same = state["config_sha256"] == run.started.get("config_sha256") and state["commit"] == run.started.get("commit")
    if not same:
        print(f"{run.out / RESUME_FILE} is from another config or commit: starting the run over", flush=True)
        return 0
    restarted = {"date": run.started["date"], "env_steps": int(rebuilt(state["metrics"], [])[-1]["env_steps"])}
    run.started = rebuilt(state["started"], {})
    run.started["restarts"] = [*run.started.get("restarts", []), restarted]
    run.metrics[:] = rebuilt(state["metrics"], [])
    run.start_time -= state["wall_time_s"]  # wall time goes on from where it stopped
    restored = rebuilt(state["learner"], learner)
    if isinstance(learner, dict):  # a trainer's named parts: the ones not loaded in place are replaced
        learner.update(restored)
    torch.set_rng_state(state["torch_rng"])
    if "cuda_rng" in state:
        torch.cuda.set_rng_state_all(state["cuda_rng"])
    return int(state["update"])


def remove_resume_state(directory: Path | None) -> None:
    if directory is not None:
        (directory / RESUME_FILE).unlink(missing_ok=True)
