"""Soft Q imitation learning, SQIL (Reddy, Dragan and Levine 2020), for discrete actions
(NAVIGATION); continuous tasks go to ``sqil_continuous.py`` (a soft actor-critic on the same rewards).

Introduced in ``notebooks/03b_baselines.ipynb``; ``python -m goalprox_tutorial train --method sqil`` runs it.
SQIL is soft Q-learning on a replay of the expert's transitions, rewarded 1, and the agent's own, rewarded 0,
in balanced batches: the agent learns to reach demonstrated states and stay on demonstrated
paths. It reads the expert's actions (learning from demonstration). Settings, and why:

- Q network: the policy's CNN encoder (``encoder``) + hidden 64 with one Q per action
  (``common.ActionNetwork``), the shape of PPO's policy network (CNN, FC 64, 4 outputs).
- Policy: Boltzmann, pi(a|s) proportional to exp(Q(s, a) / alpha), alpha = ``sqil.temperature``
  = 0.1 (untuned: rewards are 0 or 1 per step, so Q differs between actions by up to about 1, and
  0.1 makes the policy clearly prefer the better action while still sampling among near-equal
  ones); deterministic evaluation takes argmax Q.
  Exploration is this policy alone: no action noise (the authors' SQIL inherited a 0.03 noise).
- Target: the soft Bellman backup y = r + gamma (1 - terminated) alpha logsumexp(Qbar(s') / alpha),
  squared error, gamma = ``sqil.gamma`` = 0.99 (PPO's), Qbar a Polyak average of Q (``sqil.target_tau`` =
  0.005 per update). Reaching the goal terminates (no bootstrap); at the time limit the backup
  uses the true final s'.
- Replay: all expert transitions (reward 1) and a FIFO of the last 100k agent transitions
  (``sqil.buffer_size``, reward 0); each batch is half expert, half agent (``sqil.batch_size`` =
  128: 64 + 64). Updates start once the agent replay holds half a batch.
- Update-to-data ratio: one update per batched step of the ``num_envs`` = 32 environments, so 4
  replayed samples per environment step. PPO trains on each sample 4 times (4 epochs), so both
  spend about 4 gradient samples per environment step, and SQIL's wall-clock per 1M steps stays
  close to PPO's (the paper's SQIL took many times PPO's time).
- Adam, lr 3e-4 (``sqil.lr``; untuned, a usual rate for Q-learning with Adam).
- Evaluation every ``eval_interval * num_envs * num_steps`` steps (40,960), as the PPO methods.
"""

from __future__ import annotations

import copy
import os
from typing import Any, Callable

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import Categorical

from goalprox_tutorial.baselines.common import (
    ActionNetwork,
    StepLogs,
    TransitionBuffer,
    balanced_batch,
    evaluate_if_due,
    expert_transitions,
    finish_steps,
    start_steps,
)
from goalprox_tutorial.baselines.sqil_continuous import train_sqil_continuous
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.runs import TrainResult, load_training_demos, start_run
from goalprox_tutorial.tasks import get_task, make_env


class SoftQNetwork(nn.Module):
    """Q(s, .) (B, A) for states (B, *state), and its Boltzmann policy at ``temperature``."""

    def __init__(
        self, state_shape: tuple[int, ...], num_actions: int, encoder: str = "spatial", temperature: float = 0.1
    ) -> None:
        super().__init__()
        self.q = ActionNetwork(state_shape, num_actions, encoder)
        self.temperature = temperature

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return self.q(states)

    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions (B,) (argmax Q if ``deterministic``, else sampled) and their log-probabilities."""
        q_values = self(states)
        dist = Categorical(logits=q_values / self.temperature)
        actions = q_values.argmax(-1) if deterministic else dist.sample()
        return actions, dist.log_prob(actions)


def soft_bellman_targets(
    next_q: torch.Tensor, rewards: torch.Tensor, terminated: torch.Tensor, gamma: float, temperature: float
) -> torch.Tensor:
    """r + gamma (1 - terminated) V(s'), V(s') = temperature * logsumexp(Q(s', .) / temperature).
    next_q (B, A); rewards, terminated (B,). Returns (B,)."""
    soft_values = temperature * torch.logsumexp(next_q / temperature, dim=-1)
    return rewards + gamma * (~terminated).float() * soft_values


def sqil_loss(
    q_network: SoftQNetwork, target_network: SoftQNetwork, batch: dict[str, torch.Tensor], gamma: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Squared soft Bellman error of Q(s, a) on ``batch`` against the target network's backup;
    returns the loss and Q(s, a) (B,)."""
    q_taken = q_network(batch["states"]).gather(1, batch["actions"].long()[:, None])[:, 0]
    with torch.no_grad():
        targets = soft_bellman_targets(
            target_network(batch["next_states"]),
            batch["rewards"],
            batch["terminated"],
            gamma,
            target_network.temperature,
        )
    return F.mse_loss(q_taken, targets), q_taken.detach()


@torch.no_grad()
def polyak_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, parameter by parameter."""
    for target_param, param in zip(target.parameters(), source.parameters()):
        target_param.lerp_(param, tau)


def train_sqil(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.sqil.train_sqil(...)",
) -> TrainResult:
    """SQIL for ``config.total_steps`` environment steps; writes the files of ``training.train``.
    Continuous tasks train ``sqil_continuous.train_sqil_continuous``."""
    if config.sqil.batch_size < 2:
        raise ValueError(f"sqil.batch_size must be at least 2 (half expert, half agent), got {config.sqil.batch_size}")
    if not get_task(config.task).discrete:
        return train_sqil_continuous(config, out_dir, progress, on_evaluation, command)
    run = start_run(config, out_dir, command, on_evaluation)
    demos = load_training_demos(config)
    if demos.actions is None:
        raise ValueError(f"SQIL needs the expert's actions; {config.demos_path()} has none")
    data = expert_transitions(demos)
    expert = TransitionBuffer(len(data.states), reward=1.0)
    device = run.device
    expert.add(data.states.to(device), data.actions.to(device), data.next_states.to(device), data.terminal.to(device))
    agent = TransitionBuffer(config.sqil.buffer_size, reward=0.0)
    spec = get_task(config.task)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)
    q_network = SoftQNetwork(spec.state_shape, spec.num_actions, config.policy.encoder, config.sqil.temperature)
    q_network.to(device)
    target_network = copy.deepcopy(q_network).requires_grad_(False)
    optimizer = torch.optim.Adam(q_network.parameters(), lr=config.sqil.lr)

    batched_steps = config.total_steps // config.num_envs
    half = config.sqil.batch_size // 2
    logs = StepLogs()

    def parts() -> dict[str, Any]:  # what resuming needs (resume.py); the expert buffer is the demos'
        return {
            "env": env,
            "obs": obs,
            "q_network": q_network,
            "target_network": target_network,
            "optimizer": optimizer,
            "agent": agent,
            "logs": logs,
            "generator": run.generator,
        }

    resumed, done, bar = start_steps(run, parts, q_network, config, progress)
    obs = resumed["obs"]
    for step in range(done + 1, batched_steps + 1):
        with run.autocast:
            rollout, obs = collect_rollout(env, q_network, obs, 1)  # one step of every environment
            agent.add(rollout.states[0], rollout.actions[0], rollout.next_states()[0], rollout.terminated[0])
            logs.count(rollout)
            if agent.size >= half:
                batch = balanced_batch(expert, agent, config.sqil.batch_size, run.generator)
                loss, q_taken = sqil_loss(q_network, target_network, batch, config.sqil.gamma)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                polyak_update(target_network, q_network, config.sqil.target_tau)
                logs.add(
                    {
                        "losses/sqil": loss.item(),
                        "sqil/q_expert": q_taken[:half].mean().item(),
                        "sqil/q_agent": q_taken[half:].mean().item(),
                    }
                )
        bar.update(config.num_envs)
        if evaluate_if_due(run, q_network, config, step, logs, parts):
            break
    return finish_steps(run, bar, q_network, {"target": target_network.state_dict()})
