"""SQIL for continuous actions (MAZE2D, FETCH): soft actor-critic on SQIL's rewards.

``python -m goalprox_tutorial train --method sqil --task maze2d`` runs it (``baselines/sqil.py``
hands continuous tasks here). SQIL (Reddy, Dragan and Levine 2020) replays the expert's
transitions with reward 1 and the agent's with reward 0 in balanced batches; on continuous
actions its soft Q-learning is a soft actor-critic (Haarnoja et al. 2018), as in the SQIL paper's
continuous experiments. It reads the expert's actions (learning from demonstration). Settings:

- Actor: a tanh-squashed Gaussian, MLP 256-256 (ReLU) giving the mean and log-std of each action
  dimension (log-std clipped to [-20, 2]); actions in [-1, 1], the env's action box.
  Deterministic evaluation plays tanh(mean).
- Critics: two Q(s, a) MLPs 256-256 (ReLU) and their Polyak-averaged targets (``sqil.target_tau``
  per update); the backup takes the smaller target Q (clipped double Q).
- Temperature: alpha starts at ``sqil.temperature`` and is learned to keep the policy's entropy
  near -action_dim (SAC's automatic rule), with the same Adam rate.
- Target: y = r + gamma (1 - terminated) (min_j Qbar_j(s', a') - alpha log pi(a' | s')),
  a' ~ pi(. | s'); reaching the goal terminates (FETCH; MAZE2D episodes never terminate), a time
  limit bootstraps from the true final s'.
- Replay, batches, update-to-data ratio, learning rate, discount and evaluation: as discrete SQIL
  (``sqil.py``): all expert transitions + a FIFO of ``sqil.buffer_size`` agent ones, half and
  half per batch of ``sqil.batch_size``, one update per batched step of the ``num_envs`` envs.
- States are normalised by fixed statistics of the expert's states (mean, std + 1e-3), the same
  for actor and critics; the PPO methods normalise with running statistics instead.
"""

from __future__ import annotations

import copy
import math
import os
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from goalprox_tutorial.baselines.common import (
    StepLogs,
    TransitionBuffer,
    balanced_batch,
    evaluate_if_due,
    expert_transitions,
    finish_steps,
    start_steps,
)
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.runs import TrainResult, load_training_demos, start_run
from goalprox_tutorial.tasks import get_task, make_env

LOG_STD_RANGE = (-20.0, 2.0)
HIDDEN = 256


def _mlp(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, outputs)
    )


class SquashedGaussianActor(nn.Module):
    """pi(a | s): a = tanh(u), u ~ N(mean(s), std(s)), for states (B, state_dim); ``act`` is the
    evaluation interface (``evaluation.Policy``). States are normalised by fixed (mean, std)."""

    def __init__(self, state_mean: torch.Tensor, state_std: torch.Tensor, action_dim: int) -> None:
        super().__init__()
        self.register_buffer("state_mean", state_mean.float())
        self.register_buffer("state_std", state_std.float())
        self.net = _mlp(len(state_mean), 2 * action_dim)

    def normalize(self, states: torch.Tensor) -> torch.Tensor:
        return (states.float() - self.state_mean) / self.state_std

    def sample(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised actions (B, A) in (-1, 1) and their log-probabilities (B,)."""
        mean, log_std = self.net(self.normalize(states)).chunk(2, dim=-1)
        std = log_std.clamp(*LOG_STD_RANGE).exp()
        u = mean + std * torch.randn_like(mean)
        log_prob = (-0.5 * ((u - mean) / std) ** 2 - std.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        # change of variables through tanh: log|d tanh(u)/du| = 2 (log 2 - u - softplus(-2u))
        log_prob = log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), log_prob

    @torch.no_grad()
    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        if deterministic:
            mean, _ = self.net(self.normalize(states)).chunk(2, dim=-1)
            return torch.tanh(mean), torch.zeros(len(states), device=states.device)
        return self.sample(states)


class TwinQ(nn.Module):
    """Two Q(s, a) networks: states (B, state_dim), actions (B, A) -> (2, B)."""

    def __init__(self, state_mean: torch.Tensor, state_std: torch.Tensor, action_dim: int) -> None:
        super().__init__()
        self.register_buffer("state_mean", state_mean.float())
        self.register_buffer("state_std", state_std.float())
        self.nets = nn.ModuleList(_mlp(len(state_mean) + action_dim, 1) for _ in range(2))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        inputs = torch.cat([(states.float() - self.state_mean) / self.state_std, actions.float()], dim=-1)
        return torch.stack([net(inputs)[:, 0] for net in self.nets])


def critic_targets(
    actor: SquashedGaussianActor,
    target_critic: TwinQ,
    batch: dict[str, torch.Tensor],
    gamma: float,
    alpha: float,
) -> torch.Tensor:
    """r + gamma (1 - terminated) (min_j Qbar_j(s', a') - alpha log pi(a' | s')), a' ~ pi(s'): (B,)."""
    with torch.no_grad():
        next_actions, next_log_prob = actor.sample(batch["next_states"])
        next_q = target_critic(batch["next_states"], next_actions).min(dim=0).values
        soft_value = next_q - alpha * next_log_prob
        return batch["rewards"] + gamma * (~batch["terminated"]).float() * soft_value


class SoftActorCritic:
    """The actor, critics, target critics, learned temperature and their optimisers, on ``device``;
    ``update`` is one SAC step on a batch of transitions."""

    def __init__(
        self,
        state_mean: torch.Tensor,
        state_std: torch.Tensor,
        action_dim: int,
        config: TrainConfig,
        device: torch.device | str = "cpu",
    ) -> None:
        self.config = config.sqil
        self.actor = SquashedGaussianActor(state_mean, state_std, action_dim).to(device)
        self.critic = TwinQ(state_mean, state_std, action_dim).to(device)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(self.config.temperature), requires_grad=True, device=device)
        self.target_entropy = -float(action_dim)
        lr = self.config.lr
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=lr)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=lr)

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """Critics on the soft Bellman error, then the actor on alpha log pi - min Q, then alpha."""
        alpha = self.log_alpha.exp().item()
        targets = critic_targets(self.actor, self.target_critic, batch, self.config.gamma, alpha)
        q = self.critic(batch["states"], batch["actions"])  # (2, B)
        critic_loss = ((q - targets) ** 2).mean(dim=1).sum()
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        actions, log_prob = self.actor.sample(batch["states"])
        q_new = self.critic(batch["states"], actions).min(dim=0).values
        actor_loss = (alpha * log_prob - q_new).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()  # the critics' gradients from here are cleared at their next step
        self.actor_optimizer.step()

        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        self.alpha_optimizer.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_optimizer.step()
        with torch.no_grad():
            for target, source in zip(self.target_critic.parameters(), self.critic.parameters()):
                target.lerp_(source, self.config.target_tau)
        half = len(q[0]) // 2
        return {
            "losses/sqil": critic_loss.item(),
            "losses/actor": actor_loss.item(),
            "sqil/alpha": alpha,
            "sqil/q_expert": q[0, :half].mean().item(),
            "sqil/q_agent": q[0, half:].mean().item(),
        }

    def state_dict(self) -> dict[str, object]:
        return {
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
        }


def train_sqil_continuous(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.sqil.train_sqil(...)",
) -> TrainResult:
    """SQIL on a continuous task for ``config.total_steps`` environment steps; writes the files of
    ``training.train``."""
    run = start_run(config, out_dir, command, on_evaluation)
    demos = load_training_demos(config)
    if demos.actions is None:
        raise ValueError(f"SQIL needs the expert's actions; {config.demos_path()} has none")
    data = expert_transitions(demos)
    expert = TransitionBuffer(len(data.states), reward=1.0)
    device = run.device
    actions = data.actions.float().clamp(-1, 1)
    expert.add(data.states.to(device), actions.to(device), data.next_states.to(device), data.terminal.to(device))
    agent = TransitionBuffer(config.sqil.buffer_size, reward=0.0)
    spec = get_task(config.task)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)
    states = data.states.float()
    action_dim = int(np.prod(spec.action_space.shape))
    sac = SoftActorCritic(states.mean(0), states.std(0) + 1e-3, action_dim, config, device)

    batched_steps = config.total_steps // config.num_envs
    half = config.sqil.batch_size // 2
    logs = StepLogs()

    def parts() -> dict[str, Any]:  # what resuming needs (resume.py); the expert buffer is the demos'
        return {"env": env, "obs": obs, "sac": sac, "agent": agent, "logs": logs, "generator": run.generator}

    resumed, done, bar = start_steps(run, parts, sac.actor, config, progress)
    obs = resumed["obs"]
    for step in range(done + 1, batched_steps + 1):
        with run.autocast:
            rollout, obs = collect_rollout(env, sac.actor, obs, 1)  # one step of every environment
            agent.add(rollout.states[0], rollout.actions[0], rollout.next_states()[0], rollout.terminated[0])
            logs.count(rollout)
            if agent.size >= half:
                logs.add(sac.update(balanced_batch(expert, agent, config.sqil.batch_size, run.generator)))
        bar.update(config.num_envs)
        if evaluate_if_due(run, sac.actor, config, step, logs, parts):
            break
    return finish_steps(run, bar, sac.actor, sac.state_dict())
