"""The notebooks' output carries no third-party notice about things the package does not use:
gymnasium-robotics' notice about its Adroit tasks' rewards is dropped before any task imports it."""

import subprocess
import sys


def test_a_mujoco_task_prints_no_adroit_notice():
    code = "import goalprox_tutorial as gp; gp.make_env('fetch_push', num_envs=1); gp.make_env('maze2d', num_envs=1)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "Adroit" not in done.stderr, done.stderr
