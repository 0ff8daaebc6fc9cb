"""The sweep runner under faults: stopped by SIGINT or SIGTERM mid-run (no run survives it, a
rerun finishes the rest and leaves finished runs untouched), two sweeps on one results root, a
stale lock, and a final.json that does not belong to its config.json; and the Ray backend: the
same files as the process pool, and the same stop."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import STRIDED_FLAGS, tiny_config
from helpers import TINY as TINY_RUN

from goalprox_tutorial import experiments
from goalprox_tutorial.experiments import run_is_finished
from goalprox_tutorial.sweeps import RunLock

TINY = [
    "--num-envs",
    "8",
    "--num-steps",
    "16",
    "--eval-interval",
    "1",
    "--eval-episodes",
    "8",
    *STRIDED_FLAGS,
    "--proximity-pretrain-epochs",
    "1",
]


def sweep(root: Path, seeds: str, total_steps: int, processes: int = 1, backend: str = "processes") -> subprocess.Popen:
    command = [
        sys.executable,
        "-m",
        "goalprox_tutorial",
        "sweep",
        "--task",
        "navigation",
        "--methods",
        "goalprox",
        "--coverages",
        "0.25",
        "--seeds",
        seeds,
        "--total-steps",
        str(total_steps),
        "--out",
        str(root),
        "--processes",
        str(processes),
        "--progress-every",
        "1",
        "--backend",
        backend,
        *TINY,
    ]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def run_path(root: Path, seed: int) -> Path:
    return experiments.run_dir("navigation", "cov0.25", "goalprox", seed, root)


def train_processes(root: Path) -> list[int]:
    """PIDs of live processes whose command line mentions ``root`` (the sweep's train runs)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if " train " in cmdline and str(root) in cmdline:
                pids.append(int(entry.name))
    return pids


def wait_for(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("condition not met")
        time.sleep(0.2)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_a_stopped_sweep_stops_its_runs_and_a_rerun_finishes_the_rest(tmp_path, sig):
    first = sweep(tmp_path, "0", 256)  # a short run to finish
    assert first.wait(timeout=300) == 0, first.stdout.read()
    finished = (run_path(tmp_path, 0) / "final.json").read_bytes()

    long = sweep(tmp_path, "0,1", 200 * 128)  # seed 0 is done; seed 1 runs long enough to be stopped
    wait_for(lambda: (run_path(tmp_path, 1) / "metrics.csv").is_file())
    assert train_processes(tmp_path)
    long.send_signal(sig)
    output = long.communicate(timeout=60)[0]
    assert long.returncode != 0
    assert f"stopped by {sig.name}; interrupted runs: goalprox cov0.25 seed1" in output
    assert "running: goalprox cov0.25 seed1" in output or "start goalprox cov0.25 seed1" in output
    wait_for(lambda: not train_processes(tmp_path), timeout=15)
    assert not (run_path(tmp_path, 1) / "run.lock").exists()
    assert not run_is_finished(run_path(tmp_path, 1))

    rerun = sweep(tmp_path, "0,1", 256)
    output = rerun.communicate(timeout=300)[0]
    assert rerun.returncode == 0, output
    assert "1 of 2 runs already finished; running 1" in output
    assert (run_path(tmp_path, 0) / "final.json").read_bytes() == finished
    assert run_is_finished(run_path(tmp_path, 1))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_sweep_takes_its_runs_with_it(tmp_path):
    long = sweep(tmp_path, "0", 200 * 128)
    wait_for(lambda: (run_path(tmp_path, 0) / "metrics.csv").is_file())
    long.kill()  # SIGKILL: no handler runs; the runs get the parent-death signal
    long.wait()
    wait_for(lambda: not train_processes(tmp_path), timeout=20)
    lock = RunLock(run_path(tmp_path, 0))
    assert lock.holder()["pid"] == long.pid  # left behind by the killed sweep ...
    assert lock.acquire()  # ... and stale: taken over
    lock.release()
    assert not lock.path.exists()


def test_two_sweeps_on_one_root_run_each_run_once(tmp_path):
    a, b = sweep(tmp_path, "0,1", 256), sweep(tmp_path, "0,1", 256)
    outputs = [p.communicate(timeout=300)[0] for p in (a, b)]
    assert a.returncode == 0 and b.returncode == 0, outputs
    starts = [line for out in outputs for line in out.splitlines() if line.startswith("start ")]
    assert sorted(starts) == ["start goalprox cov0.25 seed0", "start goalprox cov0.25 seed1"], outputs
    for seed in (0, 1):
        assert run_is_finished(run_path(tmp_path, seed))


def test_a_lock_of_a_live_process_is_respected(tmp_path):
    directory = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        directory.mkdir()
        (directory / "run.lock").write_text(json.dumps({"pid": holder.pid, "host": os.uname().nodename}))
        assert not RunLock(directory).acquire()
    finally:
        holder.kill()
        holder.wait()
    assert RunLock(directory).acquire()


def test_a_final_json_of_another_config_is_not_finished(tmp_path):
    from goalprox_tutorial.training import train

    out = tmp_path / "run"
    train(tiny_config(TINY_RUN, total_steps=128, eval_episodes=4), out, progress=False)
    assert run_is_finished(out)
    config = json.loads((out / "config.json").read_text())
    (out / "config.json").write_text(json.dumps({**config, "seed": 7}, indent=2) + "\n")  # a new run started here
    assert not run_is_finished(out)


def test_train_into_a_finished_run_refuses_unless_overwrite(tmp_path):
    out = tmp_path / "run"
    base = [
        sys.executable,
        "-m",
        "goalprox_tutorial",
        "train",
        "--total-steps",
        "128",
        "--out",
        str(out),
        "--quiet",
        *TINY,
        "--torch-threads",
        "1",
    ]
    assert subprocess.run(base, capture_output=True).returncode == 0
    before = (out / "final.json").read_bytes()
    refused = subprocess.run([*base, "--seed", "3"], capture_output=True, text=True)
    assert refused.returncode != 0 and "holds a finished run; pass --overwrite" in refused.stderr
    assert "Traceback" not in refused.stderr and (out / "final.json").read_bytes() == before
    replaced = subprocess.run([*base, "--seed", "3", "--overwrite"], capture_output=True, text=True)
    assert replaced.returncode == 0, replaced.stderr
    assert json.loads((out / "final.json").read_text())["seed"] == 3 and run_is_finished(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no .new or .old left


def run_files(root: Path, seed: int) -> dict[str, object]:
    """What a run wrote, less what differs between two runs of it: wall-clock, dates, the results root."""
    directory = run_path(root, seed)
    final = json.loads((directory / "final.json").read_text())
    for volatile in ("wall_time_s", "date", "finished"):
        final.pop(volatile)
    final["command"] = final["command"].replace(str(root), "ROOT")
    metrics = [line.split(",") for line in (directory / "metrics.csv").read_text().splitlines()]
    wall = metrics[0].index("wall_time_s")
    return {
        "final": final,
        "config": (directory / "config.json").read_text(),
        "metrics": [row[:wall] + row[wall + 1 :] for row in metrics],
        "checkpoint": (directory / "checkpoint.pt").read_bytes(),
    }


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
def test_a_ray_sweep_writes_what_the_process_pool_writes(tmp_path):
    pool, ray = tmp_path / "pool", tmp_path / "ray"
    outputs = []
    for root, backend in ((pool, "processes"), (ray, "ray")):
        process = sweep(root, "0,1", 256, processes=2, backend=backend)
        outputs.append(process.communicate(timeout=300)[0])
        assert process.returncode == 0, outputs[-1]
    assert "0 of 2 runs already finished; running 2, 2 at a time" in outputs[1]
    for seed in (0, 1):
        assert run_is_finished(run_path(ray, seed)) and not (run_path(ray, seed) / "run.lock").exists()
        assert run_files(ray, seed) == run_files(pool, seed)
    rerun = sweep(ray, "0,1", 256, backend="ray")  # resume: nothing left to do
    assert "2 of 2 runs already finished; running 0" in rerun.communicate(timeout=120)[0]


@pytest.mark.slow  # pytest -m 'not slow' skips it (CI runs it)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_stopped_ray_sweep_stops_its_runs(tmp_path):
    long = sweep(tmp_path, "0", 200 * 128, backend="ray")
    wait_for(lambda: (run_path(tmp_path, 0) / "metrics.csv").is_file(), timeout=180)
    assert train_processes(tmp_path)
    long.send_signal(signal.SIGINT)
    output = long.communicate(timeout=60)[0]
    assert long.returncode != 0 and "stopped by SIGINT; interrupted runs: goalprox cov0.25 seed0" in output
    wait_for(lambda: not train_processes(tmp_path), timeout=20)
    assert not (run_path(tmp_path, 0) / "run.lock").exists() and not run_is_finished(run_path(tmp_path, 0))
