"""The method registry: what each ``--method`` name builds.

- the PPO methods (``config.PPO_METHODS``) differ only in their reward source for Algorithm 1:
  ``make_reward_source`` gives goal proximity (``proximity.py``), a discriminator
  (``baselines/discriminators.py``), the bfs-oracle control or a task's own reward (``task-reward``,
  how the ANT REACH expert is trained; both in ``baselines/oracle.py``);
- BC, BCO, SQIL, GoalGAIL and DDPG + HER (``ddpg-her``: on the task's success alone, how HAND
  ROTATE's expert is trained) have trainers of their own (``TRAINERS``, in ``baselines/``), which
  ``training.train`` hands them to through ``train_without_ppo``.
"""

from __future__ import annotations

import os
from typing import Callable

import torch

from goalprox_tutorial.baselines.bc import train_bc
from goalprox_tutorial.baselines.bco import train_bco
from goalprox_tutorial.baselines.discriminators import DiscriminatorReward
from goalprox_tutorial.baselines.goalgail import train_ddpg_her, train_goalgail
from goalprox_tutorial.baselines.oracle import BFSOracleReward, TaskReward
from goalprox_tutorial.baselines.sqil import train_sqil
from goalprox_tutorial.config import DISCRIMINATOR_METHODS, PPO_METHODS, TrainConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.ppo import ActorCritic
from goalprox_tutorial.proximity_variants import make_goal_proximity
from goalprox_tutorial.rollouts import RewardSource
from goalprox_tutorial.runs import TrainResult
from goalprox_tutorial.tasks import get_task

TRAINERS = {
    "bc": train_bc,
    "bco": train_bco,
    "sqil": train_sqil,
    "goalgail": train_goalgail,
    "ddpg-her": train_ddpg_her,
}


def make_reward_source(
    config: TrainConfig,
    demos: Demonstrations | None,
    generator: torch.Generator,
    policy: ActorCritic | None = None,
    device: torch.device | str = "cpu",
) -> RewardSource:
    """The reward source of ``config.method``, given only its own settings: goal proximity, a
    discriminator, the bfs-oracle or the task's own reward (these two need no ``demos``), its networks
    on ``device`` (``training.make_learner``: the run's). A discriminator with
    ``discriminator.inputs="policy"`` reads its states through the running statistics of ``policy``
    (the run's), shared; without one, through a fresh policy's."""
    num_actions = get_task(config.task).num_actions
    if config.method == "goalprox":
        return make_goal_proximity(
            demos,
            config.proximity,
            generator,
            config.max_steps,
            num_actions=num_actions,
            cut_agent_at_goal=config.cut_agent_at_goal,
            device=device,
        )
    if config.method == "bfs-oracle":
        return BFSOracleReward()
    if config.method == "task-reward":
        return TaskReward(config.task, config.state_layout)
    if config.method in DISCRIMINATOR_METHODS:
        policy_stats = None if policy is None else policy.obs_rms
        return DiscriminatorReward(
            demos,
            config.method,
            config.discriminator,
            generator,
            num_actions,
            config.cut_agent_at_goal,
            policy_stats,
            device,
        )
    raise ValueError(f"unknown method {config.method!r}; expected one of {list(PPO_METHODS)}")


def train_without_ppo(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.training.train(...)",
) -> TrainResult:
    """Run BC, BCO, SQIL, GoalGAIL or DDPG + HER (``config.method``) with the arguments of ``training.train``."""
    if config.method not in TRAINERS:
        raise ValueError(f"{config.method!r} is not a method with its own trainer; expected one of {list(TRAINERS)}")
    return TRAINERS[config.method](config, out_dir, progress, on_evaluation, command)
