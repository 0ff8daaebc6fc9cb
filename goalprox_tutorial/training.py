"""Algorithm 1 of the paper as one training routine, for every reward source.

Introduced in ``notebooks/03_online_training.ipynb``.

    pretrain the reward source offline (goal proximity: Eq. 1 on the demonstrations)
    repeat:                                                    -> ``algorithm1_iteration``
        roll out the policy in the batched environment        -> ``collect_rollout``
        reward every transition                                -> ``RewardSource.rewards``
        update the policy with PPO                             -> ``ppo.ppo_update``
        update the reward source from expert and agent states  -> ``RewardSource.update``

The reward source is the only thing that differs between goal proximity (``proximity.py``) and
the adversarial baselines (GAIfO-s, GAIfO, GAIL: ``baselines/discriminators.py``), so ``train``
is written once, and takes a reward source of one's own too. BC, BCO and SQIL do not use PPO;
``train`` hands them to their own trainers in ``baselines/``. ``TrainConfig`` (``config.py``)
holds every setting.
"""

from __future__ import annotations

import collections
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from goalprox_tutorial.baselines.bc import policy_network
from goalprox_tutorial.baselines.goalgail import ddpg_actor
from goalprox_tutorial.config import (  # noqa: F401  (re-exported: the settings live in config.py)
    CONTROL_METHODS,
    DISCRIMINATOR_METHODS,
    METHODS,
    PACKAGE_ROOT,
    PPO_METHODS,
    PRESETS,
    TrainConfig,
)
from goalprox_tutorial.devices import device_of, resolve_device
from goalprox_tutorial.experiments import config_from_json, read_metrics
from goalprox_tutorial.methods import make_reward_source, train_without_ppo  # noqa: F401 (re-exported)
from goalprox_tutorial.ppo import ActorCritic, RunningMeanStd, compute_gae, ppo_update
from goalprox_tutorial.protocol import Protocol
from goalprox_tutorial.proximity import GoalProximityReward  # noqa: F401 (re-exported)
from goalprox_tutorial.resume import remove_resume_state, resume_point, save_point
from goalprox_tutorial.rollouts import (  # noqa: F401  (re-exported for the notebooks)
    FinishedEpisodes,
    RewardSource,
    Rollout,
    StateBuffer,
    collect_rollout,
    evaluate_states,
)
from goalprox_tutorial.runs import TrainResult, load_checkpoint, load_training_demos, start_run  # noqa: F401
from goalprox_tutorial.tasks import make_env

# The authors' logged "goal completion": mean success of the last 100 training episodes (stochastic
# policy). Logged as ``train_goal_completion`` beside the fixed-seed evaluation's ``goal_completion``.
TRAIN_WINDOW = 100


class ReturnNormalizer:
    """Divide rewards by the running std of each environment's discounted return (F.3).

    Per environment G <- gamma * G + r (reset to 0 after an episode ends); rewards are divided by
    sqrt(Var[G] + 1e-8), with no mean subtracted, so the sign of a reward is kept.
    """

    def __init__(self, num_envs: int, gamma: float, device: torch.device | str = "cpu") -> None:
        self.gamma = gamma
        self.returns = torch.zeros(num_envs, dtype=torch.float64, device=device)
        self.rms = RunningMeanStd(()).to(device)

    def __call__(self, rewards: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
        """rewards, dones: (T, N). Returns normalised rewards (T, N)."""
        for t in range(len(rewards)):  # over time; vectorised over environments
            self.returns = self.returns * self.gamma + rewards[t].double()
            self.rms.update(self.returns)
            self.returns[dones[t]] = 0.0
        return (rewards / torch.sqrt(self.rms.var.float() + 1e-8)).float()


# --- the budget ---------------------------------------------------------------------------------


def steps_at_a_time(config: TrainConfig) -> int:
    """The environment steps a run of ``config`` takes at a time: a rollout (``num_envs x num_steps``)
    for the PPO methods and BCO, one batched step (``num_envs``) for SQIL, GoalGAIL and DDPG + HER;
    BC takes none (0)."""
    if config.method == "bc":
        return 0
    if config.method in ("sqil", "goalgail", "ddpg-her"):
        return config.num_envs
    return config.num_envs * config.num_steps


def budget_steps(config: TrainConfig) -> int:
    """The environment steps a run of ``config`` takes: the whole rollouts (``steps_at_a_time``) that
    fit in ``total_steps``, never more (``validate`` refuses a budget below one rollout). The
    committed 2M-step runs: 488 rollouts of 4,096, 1,998,848 steps."""
    unit = steps_at_a_time(config)
    return config.total_steps // unit * unit if unit else 0


def budget_note(config: TrainConfig) -> str | None:
    """What ``train`` prints at the start of a run whose ``total_steps`` is not a whole number of
    rollouts (the steps it takes instead); None where it is (and for BC)."""
    unit, steps = steps_at_a_time(config), budget_steps(config)
    if not unit or steps == config.total_steps:
        return None
    if config.method in ("sqil", "goalgail", "ddpg-her"):
        what = f"batched steps of {unit:,} ({config.num_envs} envs)"
    else:
        what = f"rollouts of {unit:,} steps ({config.num_envs} envs x {config.num_steps} steps)"
    return (
        f"note: total_steps={config.total_steps:,} is not a whole number of {what}: the run takes "
        f"{steps // unit:,} of them, {steps:,} steps (a run takes whole rollouts, never more than total_steps)"
    )


class RawRewards:
    """The rewards as they are (``normalize_rewards=False``)."""

    def __call__(self, rewards: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
        return rewards


# --- the training loop ------------------------------------------------------------------------


@dataclass
class Learner:
    """What Algorithm 1 carries from one iteration to the next: the batched env and the
    observation to continue from, the policy and its optimiser, the reward source, the return
    normaliser and the outcomes of the last ``TRAIN_WINDOW`` training episodes."""

    config: TrainConfig
    env: Any
    obs: np.ndarray
    model: ActorCritic
    optimizer: torch.optim.Optimizer
    reward_source: RewardSource
    normalizer: ReturnNormalizer | RawRewards
    generator: torch.Generator
    recent_episodes: collections.deque = field(default_factory=lambda: collections.deque(maxlen=TRAIN_WINDOW))


def make_learner(config: TrainConfig, generator: torch.Generator, reward_source: RewardSource | None = None) -> Learner:
    """Env -> policy -> reward source (``make_reward_source`` unless one is given; a discriminator
    on the policy's normalised states shares its statistics) -> optimiser, in this order (the order
    fixes the random numbers of a seed). The policy, the reward source and the return normaliser live
    on ``config.device`` (a reward source of one's own gets its rollouts there); the env on the CPU."""
    device = resolve_device(config.device)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)
    model = policy_network(config).to(device)
    if config.init_policy:  # a second stage: after the fresh initialisation, so a seed draws the same numbers
        model.load_state_dict(initial_policy(config))
    if reward_source is None:
        demos = None if config.method in CONTROL_METHODS else load_training_demos(config)
        reward_source = make_reward_source(config, demos, generator, policy=model, device=device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.ppo.learning_rate, eps=1e-5, fused=True)
    normalizer = (
        ReturnNormalizer(config.num_envs, config.ppo.gamma, device) if config.normalize_rewards else RawRewards()
    )
    return Learner(config, env, obs, model, optimizer, reward_source, normalizer, generator)


def initial_policy(config: TrainConfig) -> dict[str, torch.Tensor]:
    """The policy state dict of the finished run ``config.init_policy``, which must be of the same
    task and policy network as ``config``."""
    start = load_trained(config.init_policy)
    if (start.config.task, start.config.policy) != (config.task, config.policy):
        raise ValueError(
            f"init_policy={config.init_policy!r} is a {start.config.task} run with policy {start.config.policy}; "
            f"this run needs a {config.task} policy {config.policy}"
        )
    return start.model.state_dict()


def algorithm1_iteration(learner: Learner) -> dict[str, float]:
    """One iteration of Algorithm 1: roll out -> reward -> PPO update -> reward-source update.
    ``Protocol`` (``protocol.py``) says when the state statistics and the reward source update and
    where returns bootstrap. Returns the iteration's logs (training episodes, reward, PPO and
    reward-source statistics)."""
    config, model, source, protocol = learner.config, learner.model, learner.reward_source, Protocol.of(learner.config)
    rollout, learner.obs = collect_rollout(
        learner.env, model, learner.obs, config.num_steps, with_values=protocol.acting_values
    )
    early_logs = protocol.before_rewards(learner, rollout)
    raw_rewards, reward_logs = source.rewards(rollout)
    rewards = learner.normalizer(raw_rewards, rollout.dones)
    values, next_values = protocol.values(learner, rollout)
    advantages, returns = compute_gae(
        rewards,
        values,
        next_values,
        protocol.return_ends(rollout),
        rollout.dones,
        config.ppo.gamma,
        config.ppo.gae_lambda,
    )
    batch = rollout.ppo_batch(advantages, returns, values)
    ppo_logs = ppo_update(model, learner.optimizer, batch, config.ppo, learner.generator)
    source_logs = {**early_logs, **protocol.after_ppo(learner, rollout)}
    episodes = int(rollout.dones.sum())
    learner.recent_episodes.extend(rollout.success[rollout.dones].tolist())  # time-major: as they ended
    recent = learner.recent_episodes
    return {
        **({"train_goal_completion": float(np.mean(recent))} if recent else {}),
        "train/success_rate": float(rollout.success[rollout.dones].sum()) / max(episodes, 1),
        "train/episodes": episodes,
        "reward/raw_mean": raw_rewards.mean().item(),
        **reward_logs,
        **ppo_logs,
        **source_logs,
    }


def train(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.training.train(...)",
    reward_source: RewardSource | None = None,
) -> TrainResult:
    """Algorithm 1. ``on_evaluation(row)`` is called with each evaluation's metrics; a true
    return value stops training early. ``reward_source`` replaces the method's own (any
    ``RewardSource``: a student's class plugs in here). With ``out_dir``, writes there (each
    file atomically)

    - ``config.json`` at the start, ``metrics.csv`` after every evaluation;
    - ``checkpoint.pt`` (state dicts: load with ``torch.load(..., weights_only=True)``) and
      ``final.json`` (final goal completion, steps, wall-clock and provenance: ``command``,
      seed, commit, date, machine, versions) at the end.

    The run takes whole rollouts, ``budget_steps(config)`` steps: floor(total_steps / rollout)
    rollouts, never more than ``total_steps``; where that is fewer, it prints so first (``budget_note``).
    BC, BCO and SQIL do not use PPO: they go to their own trainers, which write the same files.
    """
    config.validate()
    if note := budget_note(config):  # the budget in whole rollouts, said where it differs from total_steps
        print(note, flush=True)
    if config.method not in PPO_METHODS:  # BC, BCO, SQIL, GoalGAIL
        if reward_source is not None:
            raise ValueError(f"{config.method} has no reward source to replace; use a PPO method")
        return train_without_ppo(config, out_dir, progress, on_evaluation, command)
    run = start_run(config, out_dir, command, on_evaluation)
    learner = make_learner(config, run.generator, reward_source)
    resumable = reward_source is None  # a reward source of one's own may hold state resume.py cannot see

    steps_per_update = config.num_envs * config.num_steps
    num_updates = config.total_steps // steps_per_update
    done = resume_point(run, learner) if resumable else 0  # an interrupted run goes on where it stopped
    if not done and not run.metrics:
        with run.autocast:
            pretrain_logs = learner.reward_source.pretrain()
        run.evaluate(learner.model, 0, pretrain_logs)
        if resumable:
            save_point(run, learner, 0)
    bar = tqdm(
        total=num_updates * steps_per_update,
        initial=done * steps_per_update,
        desc=f"{config.method} {config.task}",
        unit="step",
        unit_scale=True,
        disable=not progress,
    )
    for update in range(done + 1, num_updates + 1):
        if config.ppo.anneal_lr:  # linear decay over lr_schedule_steps (the paper's 5M by default)
            progress_fraction = (update - 1) * steps_per_update / (config.lr_schedule_steps or config.total_steps)
            learner.optimizer.param_groups[0]["lr"] = config.ppo.learning_rate * max(1.0 - progress_fraction, 0.0)
        with run.autocast:
            logs = algorithm1_iteration(learner)
        bar.update(steps_per_update)
        if update % config.eval_interval == 0 or update == num_updates:
            stop = run.evaluate(learner.model, update * steps_per_update, logs)
            bar.set_postfix(goal_completion=f"{run.metrics[-1]['goal_completion']:.2f}")
            if resumable and not stop and update < num_updates:
                save_point(run, learner, update)
            if stop:
                break
    bar.close()
    source = learner.reward_source
    result = run.finish(learner.model, {"reward_source": source.state_dict()}, source)
    remove_resume_state(run.out)
    return result


def load_trained(run_dir: str | os.PathLike) -> TrainResult:
    """A finished run of goalprox, a discriminator baseline, BC, BCO, GoalGAIL or DDPG + HER, rebuilt
    without retraining: its config (``config.json``), metrics, policy (GoalGAIL, DDPG + HER: the
    deterministic actor) and trained reward source (``checkpoint.pt``, checked by
    ``runs.load_checkpoint``), on the CPU wherever it trained. The reward source of the methods with
    their own trainers is a ``RewardSource()``."""
    directory = Path(run_dir)
    checkpoint = load_checkpoint(directory)  # first: a clear error for an unfinished run
    config = config_from_json(json.loads((directory / "config.json").read_text()))
    if config.method not in (*PPO_METHODS, "bc", "bco", "goalgail", "ddpg-her"):
        raise ValueError(
            f"load_trained rebuilds PPO methods, BC, BCO, GoalGAIL and DDPG + HER; {directory} holds a "
            f"{config.method} run"
        )
    model = ddpg_actor(config) if config.method in ("goalgail", "ddpg-her") else policy_network(config)
    model.load_state_dict(checkpoint["policy"])
    model.eval()
    source = RewardSource()
    if config.method in PPO_METHODS:  # a discriminator on the policy's normalised states reads its final statistics
        demos = None if config.method in CONTROL_METHODS else load_training_demos(config)
        source = make_reward_source(config, demos, torch.Generator().manual_seed(config.seed), policy=model)
        source.load_state_dict(checkpoint.get("reward_source", {}))
    return TrainResult(model, source, read_metrics(directory), config)


def trained_expert(run_dir: str | os.PathLike) -> tuple[Callable[[np.ndarray], np.ndarray], dict[str, Any]]:
    """The deterministic policy of a finished training run (ANT REACH's expert: PPO on the task's
    reward, ``--method task-reward``; DDPG + HER's actor, ``--method ddpg-her``) as an expert, and
    its description for the metadata."""
    run_dir = Path(run_dir)
    if not (run_dir / "final.json").is_file():
        raise FileNotFoundError(
            f"no trained expert at {run_dir} (final.json missing); train one with python -m goalprox_tutorial "
            f"train --task ant_reach --method task-reward --noise 0 (ANT REACH) or --task hand_rotate --method "
            f"ddpg-her --noise 0 (HAND ROTATE), --out {run_dir} (data/README.md: the experts)"
        )
    trained = load_trained(run_dir)
    final = json.loads((run_dir / "final.json").read_text())
    kind = {"task-reward": "ppo_on_the_task_reward", "ddpg-her": "ddpg_her_on_the_task_success"}
    description = kind.get(trained.config.method, trained.config.method)
    act = deterministic_actions(trained.model)
    return act, {"expert": description, "expert_commit": final.get("commit"), "expert_run": run_dir.name}


def deterministic_actions(model: torch.nn.Module) -> Callable[[np.ndarray], np.ndarray]:
    """A policy's deterministic actions as a function of numpy states (N, *state) -> (N, ...), for
    experts and ``rendering.episode_frames``."""

    device = device_of(model)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            actions, _ = model.act(torch.as_tensor(obs).to(device), deterministic=True)
        return actions.cpu().numpy()

    return act
