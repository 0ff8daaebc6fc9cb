"""Sweeps that fill the results layout (``experiments.py``): every (method, setting, seed) as
its own ``python -m goalprox_tutorial train`` process, a few at a time.

A sweep can be stopped and trusted:

- **stop**: SIGINT (Ctrl-C) or SIGTERM stops the sweep and every run it started (each run is
  its own process group, and dies with the sweep even if the sweep is killed: Linux's
  parent-death signal); the interrupted runs are named and the sweep exits non-zero;
- **lock**: a run directory being worked on holds ``run.lock`` (PID, host, start time), so two
  sweeps over one results root never run the same run twice; a lock whose process is dead is
  taken over;
- **resume**: a run is finished only when its ``final.json`` belongs to its ``config.json``
  (``run_is_finished``), so a rerun skips exactly what is done, and an interrupted PPO-method run
  goes on from its last evaluation (``resume.py``);
- **progress**: a line per run start and end, and every ``progress_every`` seconds the running
  runs' latest step and goal completion.

Two launchers start the runs, with the same commands, files, locks and resume rule:

- ``LocalProcesses`` (the default): ``train`` processes on this machine, one per CPU core;
- ``RayTasks`` (``sweep --backend ray [--address HOST:PORT]``): each run a Ray task of
  ``torch_threads`` CPUs that starts the same ``train`` command on whichever node Ray picks, so a
  sweep scales to a cluster. The results root must be one shared filesystem seen at the same path
  by every node (e.g. NFS); the sweep (the Ray driver) holds the run locks on its own host.
"""

from __future__ import annotations

import ctypes
import datetime
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Protocol

from goalprox_tutorial.config import METHODS
from goalprox_tutorial.experiments import RESULTS_ROOT, read_final, run_dir, run_is_finished, setting_name
from goalprox_tutorial.tasks import get_task

LOCK_NAME = "run.lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


class RunLock:
    """``run.lock`` in a run directory: who works on it (PID, host, start time)."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / LOCK_NAME

    def holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def acquire(self) -> bool:
        """Take the lock; False if a live process (or another host) holds it. A lock of a dead
        process on this host is stale and taken over."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self.holder()
                if holder is not None and (holder.get("host") != me["host"] or _alive(int(holder.get("pid", -1)))):
                    return False
                self.path.unlink(missing_ok=True)  # stale: its process is gone
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            return True
        return False

    def release(self) -> None:
        holder = self.holder()
        if holder is not None and holder.get("pid") == os.getpid() and holder.get("host") == socket.gethostname():
            self.path.unlink(missing_ok=True)


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep and where it writes; ``value`` is its coverage or noise (``knob``)."""

    task: str
    method: str
    knob: str
    value: float
    seed: int
    directory: Path

    @property
    def setting(self) -> str:
        return setting_name(self.knob, self.value)

    @property
    def name(self) -> str:
        return f"{self.directory.parent.name} {self.setting} seed{self.seed}"

    @property
    def finished(self) -> bool:
        return run_is_finished(self.directory)

    def command(self, total_steps: int, torch_threads: int, extra_args: list[str]) -> list[str]:
        """The ``train`` command line of this run; ``extra_args`` are passed on unchanged."""
        return [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "train",
            "--task",
            self.task,
            "--method",
            self.method,
            f"--{self.knob}",
            str(self.value),
            "--seed",
            str(self.seed),
            "--total-steps",
            str(total_steps),
            "--torch-threads",
            str(torch_threads),
            "--quiet",
            "--out",
            str(self.directory),
            *extra_args,
        ]

    def latest(self) -> str:
        """The run's latest evaluation, from its ``metrics.csv``: "512,000 steps, goal completion 0.42"."""
        try:
            lines = (self.directory / "metrics.csv").read_text().splitlines()
            row = dict(zip(lines[0].split(","), lines[-1].split(",")))
            return f"{int(float(row['env_steps'])):,} steps, goal completion {float(row['goal_completion']):.2f}"
        except (FileNotFoundError, IndexError, KeyError, ValueError):
            return "starting"


def sweep_runs(
    task: str,
    methods: list[str],
    values: list[float],
    seeds: list[int],
    root: Path = RESULTS_ROOT,
    variant: str = "",
) -> list[SweepRun]:
    """Every (method, setting, seed) of a sweep, seed by seed (so a partial sweep has whole seeds);
    ``values`` are coverages (NAVIGATION, MAZE2D) or noise factors (FETCH). A ``variant`` names
    the runs' directories ``<method>+<variant>``."""
    if not methods:
        raise ValueError(f"no methods given; expected some of {list(METHODS)}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; expected some of {list(METHODS)}")
    knob = get_task(task).knob
    return [
        SweepRun(
            task,
            method,
            knob,
            float(value),
            seed,
            run_dir(task, setting_name(knob, value), f"{method}+{variant}" if variant else method, seed, root),
        )
        for seed in seeds
        for value in values
        for method in methods
    ]


class SweepInterrupted(RuntimeError):
    """A sweep stopped by SIGINT or SIGTERM; its running runs were stopped too."""


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the sweep dies, however it dies (Linux prctl)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: Ctrl-C and SIGTERM still stop the runs
        pass


def _stop(process: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGTERM to the run's process group, SIGKILL after ``grace_s``."""
    for sig, wait in ((signal.SIGTERM, grace_s), (signal.SIGKILL, None)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def _start_train(command: list[str], log_path: Path, cwd: str | None = None) -> subprocess.Popen:
    """``command`` as its own process group, output to ``log_path``, dying with its parent."""
    with open(log_path, "w") as output:
        return subprocess.Popen(
            command,
            cwd=cwd,
            stdout=output,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )


class Launcher(Protocol):
    """Starts, watches and stops ``train`` runs for ``run_sweep``."""

    slots: int  # runs at a time

    def start(self, command: list[str], directory: Path) -> Any:
        """Start ``command`` (its output to ``<directory>/train.log``); returns a handle."""

    def exit_code(self, handle: Any) -> int | None:
        """The run's exit status, None while it runs."""

    def stop(self, handle: Any) -> None:
        """Stop the run and everything it started."""


class LocalProcesses:
    """Runs as ``train`` processes on this machine, ``slots`` at a time (default: one per core)."""

    def __init__(self, slots: int | None = None) -> None:
        self.slots = slots or os.cpu_count() or 1

    def start(self, command: list[str], directory: Path) -> subprocess.Popen:
        return _start_train(command, directory / "train.log")

    def exit_code(self, handle: subprocess.Popen) -> int | None:
        return handle.poll()

    def stop(self, handle: subprocess.Popen) -> None:
        _stop(handle)


def _train_on_node(command: list[str], cwd: str, directory: str, lock: dict) -> int:
    """A Ray task: check that this node sees the run directory (its lock, as the driver wrote it),
    then run ``command`` with this node's Python and wait; a cancelled task stops its run."""
    holder = RunLock(Path(directory)).holder()
    if holder != lock:
        raise RuntimeError(
            f"{directory} (locked by the sweep on {lock['host']}) is not visible on node {socket.gethostname()}: "
            "a Ray sweep needs its results root on a filesystem every node shares, at the same path"
        )
    process = _start_train([sys.executable, *command[1:]], Path(directory) / "train.log", cwd=cwd)
    try:
        return process.wait()
    except BaseException:  # ray.cancel raises KeyboardInterrupt here
        _stop(process)
        raise


class RayTasks:
    """Runs as Ray tasks of ``torch_threads`` CPUs each, on a local Ray instance (``address``
    None: ``ray.init(num_cpus=slots or os.cpu_count())``) or the cluster at ``address``.

    ``slots``: runs at a time (default: as many as the cluster's CPUs hold)."""

    def __init__(self, address: str | None = None, slots: int | None = None, torch_threads: int = 1) -> None:
        try:
            import ray
        except ImportError as error:  # pragma: no cover - ray is in requirements.txt
            raise ImportError("the ray backend needs ray: pip install ray") from error
        self.ray = ray
        if address is None:
            ray.init(num_cpus=slots or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = slots or max(1, cpus // torch_threads)
        self.task = ray.remote(num_cpus=torch_threads, max_retries=0)(_train_on_node)
        self.directories: dict[Any, Path] = {}

    def start(self, command: list[str], directory: Path) -> Any:
        lock = RunLock(directory).holder()
        handle = self.task.remote(command, os.getcwd(), str(directory.resolve()), lock)
        self.directories[handle] = directory
        return handle

    def exit_code(self, handle: Any) -> int | None:
        ready, _ = self.ray.wait([handle], timeout=0)
        if not ready:
            return None
        directory = self.directories.pop(handle)
        try:
            return int(self.ray.get(handle))
        except self.ray.exceptions.RayError as error:  # the task itself failed: say why in train.log
            with open(directory / "train.log", "a") as output:
                output.write(f"the Ray task of this run failed: {error}\n")
            return -1

    def stop(self, handle: Any) -> None:
        self.ray.cancel(handle)  # KeyboardInterrupt in the task: it stops its run
        ready, _ = self.ray.wait([handle], timeout=15)
        if not ready:
            self.ray.cancel(handle, force=True)  # kills the worker; the run gets the parent-death signal

    def close(self) -> None:
        self.ray.shutdown()


def run_sweep(
    runs: list[SweepRun],
    total_steps: int,
    extra_args: list[str],
    launcher: Launcher | None = None,
    torch_threads: int = 1,
    log: Callable[[str], None] = print,
    progress_every: float = 60.0,
    poll_s: float = 0.5,
) -> list[SweepRun]:
    """Run the unfinished ``runs``, ``launcher.slots`` at a time (default ``LocalProcesses()``:
    one per CPU core), each a ``train`` process with ``torch_threads`` threads, its output in
    ``<run>/train.log``. Runs that another live sweep holds the lock of are left to it. Returns
    the failed runs; raises ``SweepInterrupted`` on SIGINT/SIGTERM after stopping every run it started."""
    launcher = launcher or LocalProcesses()
    todo = [run for run in runs if not run.finished]
    log(
        f"{len(runs) - len(todo)} of {len(runs)} runs already finished; running {len(todo)}, {launcher.slots} at a time"
    )
    received: list[int] = []
    handlers = {
        sig: signal.signal(sig, lambda signum, _frame: received.append(signum))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    running: dict[SweepRun, tuple[Any, float, RunLock]] = {}
    failures, elsewhere, done = [], [], 0
    last_progress = time.monotonic()
    try:
        queue = list(todo)
        while (queue or running) and not received:
            while queue and len(running) < launcher.slots and not received:
                run = queue.pop(0)
                lock = RunLock(run.directory)
                if run.finished:  # meanwhile, by another sweep
                    continue
                if not lock.acquire():
                    elsewhere.append(run)
                    log(f"{run.name}: locked by another sweep ({lock.holder()}); left to it")
                    continue
                handle = launcher.start(run.command(total_steps, torch_threads, extra_args), run.directory)
                running[run] = (handle, time.perf_counter(), lock)
                log(f"start {run.name}")
            for run, (handle, start, lock) in list(running.items()):
                code = launcher.exit_code(handle)
                if code is None:
                    continue
                del running[run]
                lock.release()
                done += 1
                minutes = (time.perf_counter() - start) / 60
                if code == 0 and run.finished:
                    result = read_final(run.directory)
                    log(
                        f"[{done}/{len(todo)}] {run.name}: goal completion {result['goal_completion']:.3f} "
                        f"({minutes:.1f} min)"
                    )
                else:
                    failures.append(run)
                    log(f"[{done}/{len(todo)}] {run.name} FAILED (exit {code}); see {run.directory / 'train.log'}")
            if running and time.monotonic() - last_progress >= progress_every:
                last_progress = time.monotonic()
                log("running: " + "; ".join(f"{run.name} {run.latest()}" for run in running))
            time.sleep(poll_s)
    finally:
        for handle, _, lock in running.values():
            launcher.stop(handle)
            lock.release()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    if received:
        names = ", ".join(run.name for run in running) or "none"
        raise SweepInterrupted(f"stopped by {signal.Signals(received[0]).name}; interrupted runs: {names}")
    return failures
