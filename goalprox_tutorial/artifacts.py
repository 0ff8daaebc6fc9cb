"""Writing artifacts safely, and their provenance: the command, versions, commit, date, machine."""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import tempfile
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import torch

VERSIONED_PACKAGES = ("goalprox_tutorial", "numpy", "gymnasium", "gymnasium-robotics", "mujoco", "torch")
REPO_ROOT = Path(__file__).resolve().parents[1]


def versions() -> dict[str, str]:
    """Python's and the dependencies' versions."""
    found = {"python": platform.python_version()}
    for package in VERSIONED_PACKAGES:
        try:
            found[package] = importlib_metadata.version(package)
        except importlib_metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found


def git_commit() -> str:
    """The commit of the package's checkout (with ``-dirty`` for uncommitted changes), or "unknown"."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no", "goalprox_tutorial"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "processor": platform.machine(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
    }


def repository_command(command: str) -> str:
    """``command`` with the folder after ``--out`` named relative to the repository where it lies
    inside it (``--out data/results/navigation/...``, as the README's commands name it), so a
    committed run records where it lives, not a machine's absolute path; else unchanged."""
    try:
        words = shlex.split(command)
    except ValueError:
        return command
    for i, word in enumerate(words):
        flag, equals, value = word.partition("=")
        if flag != "--out" or (not equals and i + 1 == len(words)):
            continue
        value = value if equals else words[i + 1]
        try:
            relative = (Path.cwd() / value).resolve().relative_to(REPO_ROOT).as_posix()
        except (ValueError, OSError):
            continue
        if equals:
            words[i] = f"--out={relative}"
        else:
            words[i + 1] = relative
        return " ".join(shlex.quote(w) for w in words)
    return command


def provenance(command: str) -> dict[str, Any]:
    """Everything needed to say how a result was made (the command as ``repository_command`` names it)."""
    return {
        "command": repository_command(command),
        "commit": git_commit(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine(),
        "versions": versions(),
    }


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` via a temporary file and a rename: a crash leaves no half file."""
    path = Path(path)
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(handle, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
