"""Recipe: Stable-Baselines3's PPO trained on the goal-proximity reward, on NAVIGATION 25% and MAZE2D 50%.

    python recipes/sb3_goalprox.py   # 299,008 steps on each task, one torch thread: ~13 min on 2 busy cores

The course's own PPO, the package's reward: ``gymnasium.make_vec`` builds the task's batched env
(the registered id, ``goalprox_tutorial/Navigation-v0``), ``sb3.BatchedVecEnv`` gives it SB3's
``VecEnv`` interface, ``sb3.VecGoalProximityReward`` replaces its reward with Eq. 5 of the
package's ``GoalProximityReward`` (the run's demonstrations, Table 2-3 settings), SB3's
``VecNormalize`` normalises the returns (F.3; MAZE2D: the states too), and
``sb3.GoalProximityCallback`` pretrains with Eq. 1 before learning and runs Eq. 2 after every
rollout. PPO takes the package's settings (``sb3.ppo_kwargs``: rollout, minibatches, epochs,
learning-rate decay over the paper's 5M steps) and network (``sb3.policy_kwargs``: the F.2 CNN as
SB3's features extractor on NAVIGATION's one-hot grids, which need no image rescaling --
``normalize_images=False``; 256-256 tanh MLPs on MAZE2D's states). Goal completion is measured on
the package's 200 fixed evaluation episodes (``evaluation.goal_completion``), before and after.

Its own check: on each task goal completion rises by at least ``MIN_GAIN`` over the untrained policy
(measured, seed 0, 2026-12-24 on the 2-core machine beside other training runs: NAVIGATION 0.060 ->
0.160 in 8.0 min, where the package's own loop reaches 0.155 at the same budget and seed, see
``benchmarks/sb3_vs_package.py``; MAZE2D 0.005 -> 0.190 in 5.3 min).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import goalprox_tutorial  # noqa: F401  (registers the tasks with gymnasium)
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.evaluation import TRAINING_SEED_STRIDE, goal_completion
from goalprox_tutorial.methods import make_reward_source
from goalprox_tutorial.registration import env_id
from goalprox_tutorial.sb3 import (
    BatchedVecEnv,
    GoalProximityCallback,
    SB3Policy,
    VecGoalProximityReward,
    normalized,
    policy_kwargs,
    ppo_kwargs,
)
from goalprox_tutorial.training import budget_steps, load_training_demos

MIN_GAIN = {"navigation": 0.07, "maze2d": 0.10}  # goal completion over the untrained policy's (~2 and ~5 std errors)


class Report(BaseCallback):
    """A line every ``every`` rollouts: steps, training episodes' success, Eq. 2's loss, minutes."""

    def __init__(self, proximity: GoalProximityCallback, every: int = 10) -> None:
        super().__init__()
        self.proximity, self.every, self.start, self.rollouts = proximity, every, time.perf_counter(), 0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1
        if self.rollouts % self.every == 0:
            logs, minutes = self.proximity.last_logs, (time.perf_counter() - self.start) / 60
            success, loss = logs.get("train/success_rate", float("nan")), logs.get("proximity/loss", float("nan"))
            steps = self.num_timesteps
            print(f"  {steps:>9,} steps: training success {success:.2f}, Eq. 2 loss {loss:.3f}, {minutes:.1f} min")


def train_sb3(config: TrainConfig, eval_episodes: int = 200, progress: bool = True) -> dict[str, Any]:
    """SB3's PPO on the goal-proximity reward with the settings of ``config`` (task, demonstrations,
    PPO and proximity sections, seed, ``budget_steps(config)`` steps). Returns goal completion on
    ``eval_episodes`` fixed episodes before and after training, the training seconds and the logs."""
    if config.method != "goalprox":
        raise ValueError(f"this recipe trains goalprox, got method {config.method!r}")
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    torch.manual_seed(config.seed)  # the proximity ensemble's initialisation, as train() seeds it
    generator = torch.Generator().manual_seed(config.seed)
    source = make_reward_source(config, load_training_demos(config), generator)  # proximity.GoalProximityReward
    env = gym.make_vec(env_id(config.task), num_envs=config.num_envs, **config.env_params())  # the batched env
    venv = normalized(VecGoalProximityReward(BatchedVecEnv(env), source), config)
    # the model's seed seeds torch and the env: copy i plays the episodes of seed 10_000 * seed + i, as in train()
    model = PPO(
        "MlpPolicy",
        venv,
        policy_kwargs=policy_kwargs(config),
        seed=config.seed * TRAINING_SEED_STRIDE,
        **ppo_kwargs(config, budget_steps(config)),
    )
    policy, env_params = SB3Policy(model), config.env_params(evaluation=True)  # as train() evaluates
    start_completion = goal_completion(policy, config.task, env_params, eval_episodes, seed=config.seed)
    proximity = GoalProximityCallback()
    callbacks = CallbackList([proximity, Report(proximity)] if progress else [proximity])
    started = time.perf_counter()
    model.learn(budget_steps(config), callback=callbacks)
    seconds = time.perf_counter() - started
    greedy = goal_completion(policy, config.task, env_params, eval_episodes, deterministic=True, seed=config.seed)
    return {
        "task": config.task,
        "steps": model.num_timesteps,
        "rollouts": proximity.updates,
        "seconds": seconds,
        "goal_completion_start": start_completion,
        "goal_completion": goal_completion(policy, config.task, env_params, eval_episodes, seed=config.seed),
        "goal_completion_deterministic": greedy,
        "pretrain": proximity.pretrain_logs,
        "last_logs": proximity.last_logs,
    }


def main() -> int:
    failed = []
    for task in ("navigation", "maze2d"):  # fast=True: NAVIGATION at 25% coverage, MAZE2D at 50%, 300k steps
        config = TrainConfig.for_task(task, fast=True, torch_threads=1)
        knob = f"coverage {config.coverage:g}"
        print(f"SB3 PPO + goal proximity on {task} ({knob}), {budget_steps(config):,} steps", flush=True)
        result = train_sb3(config)
        gain = result["goal_completion"] - result["goal_completion_start"]
        print(
            f"{task}: goal completion {result['goal_completion_start']:.3f} -> {result['goal_completion']:.3f} "
            f"(deterministic {result['goal_completion_deterministic']:.3f}) on 200 fixed episodes, "
            f"{result['seconds'] / 60:.1f} min",
            flush=True,
        )
        if gain < MIN_GAIN[task]:
            failed.append(f"{task}: goal completion rose by {gain:.3f}, less than {MIN_GAIN[task]}")
    for line in failed:
        print(f"did not learn: {line}")
    print("learned on both tasks" if not failed else "check failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
