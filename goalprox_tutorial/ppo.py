"""A compact PPO (Schulman et al. 2017) with the settings of the paper's Table 2.

Introduced in ``notebooks/03_online_training.ipynb``. Readable in one sitting:

- ``ActorCritic``: the policy and value networks of appendix F.2;
- ``RunningMeanStd``: running observation normalisation (off for NAVIGATION, Table 2), kept in
  the policy's state dict and frozen at evaluation;
- ``compute_gae``: generalised advantage estimation that bootstraps on truncation (time limit)
  but not on termination (goal reached); ``PPOConfig.bootstrap_truncation=False`` gives the
  authors' code, which bootstrapped on neither;
- ``ppo_update``: clipped surrogate + (clipped) value loss - entropy bonus, advantage
  normalisation per minibatch (or once per rollout, the authors'), gradient-norm clipping.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions import Categorical, Distribution, Normal

from goalprox_tutorial.networks import GridEncoder

POLICY_HEADS = ("paper", "code")
OBS_STATS_UPDATES = ("after_update", "before_update")  # PolicyConfig.obs_stats_update
ADVANTAGE_SCOPES = ("minibatch", "rollout")  # PPOConfig.advantage_scope


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings; defaults are Table 2's NAVIGATION column."""

    # The authors' code used 1e-3; Table 2 says 3e-4, with which even a perfect dense reward
    # (the bfs-oracle control) learns NAVIGATION more slowly (a deviation: REPRODUCTION.md).
    learning_rate: float = 1e-3
    anneal_lr: bool = True  # linear decay to 0 over training
    epochs: int = 4  # 4 (NAVIGATION), 10 (others)
    minibatches: int = 4  # 4 (NAVIGATION), 32 (others)
    gamma: float = 0.99  # discount
    gae_lambda: float = 0.95  # lambda of generalised advantage estimation
    clip_coef: float = 0.2  # epsilon of the clipped surrogate
    clip_value: bool = True  # the authors' code clipped the value loss too
    value_coef: float = 0.5  # weight of the value loss
    entropy_coef: float = 0.01  # 0.01 (NAVIGATION), 0.001 (others)
    max_grad_norm: float = 0.5  # gradient-norm clipping
    normalize_advantages: bool = True  # to mean 0, std 1 (over advantage_scope)
    advantage_scope: str = "minibatch"  # normalise over each "minibatch" or once over the "rollout" (authors)
    bootstrap_truncation: bool = True  # bootstrap V at time-outs; the authors' code did not


class RunningMeanStd(nn.Module):
    """Running mean and variance of a stream of arrays (Chan et al.'s parallel update).

    Buffers, so they are saved in the state dict of the module that owns it.
    """

    def __init__(self, shape: tuple[int, ...] = (), epsilon: float = 1e-4) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(shape, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(epsilon, dtype=torch.float64))

    def update(self, batch: torch.Tensor) -> None:
        """Fold in ``batch`` of shape (B, *shape)."""
        batch = batch.double()
        batch_mean, batch_var, batch_count = batch.mean(0), batch.var(0, unbiased=False), batch.shape[0]
        delta = batch_mean - self.mean
        total = self.count + batch_count
        self.mean += delta * batch_count / total
        m2 = self.var * self.count + batch_var * batch_count + delta**2 * self.count * batch_count / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def normalize(self, x: torch.Tensor, clip: float = 10.0) -> torch.Tensor:
        return ((x - self.mean.float()) / torch.sqrt(self.var.float() + 1e-8)).clamp(-clip, clip)


def _mlp(sizes: tuple[int, ...], activation: type[nn.Module]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(activation())
    return nn.Sequential(*layers)


def _orthogonal_(layer: nn.Linear, gain: float) -> None:
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)


class _GridFeatures(nn.Module):
    """The CNN of ``networks.GridEncoder`` for one network, optionally followed by a
    fully-connected layer of ``hidden`` units (ReLU): (B, H, W, C) -> (B, features)."""

    def __init__(self, state_shape: tuple[int, ...], encoder: str, hidden: int) -> None:
        super().__init__()
        self.cnn = GridEncoder(state_shape, encoder)
        self.fc = nn.Sequential(nn.Linear(self.cnn.features, hidden), nn.ReLU()) if hidden else nn.Identity()
        self.features = hidden or self.cnn.features

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return self.fc(self.cnn(states)[0])


class ActorCritic(nn.Module):
    """Policy pi(a|s) and value V(s) of appendix F.2.

    Grid states (NAVIGATION): a CNN encoder (``networks.GridEncoder``), then ``heads``:

    - ``"paper"`` (default): F.2 as written -- two fully-connected layers of 64 (ReLU) for the
      actor and for the critic, PyTorch's default initialisation;
    - ``"code"``: the authors' code -- one fully-connected layer of 64 (ReLU) after the CNN, part
      of the encoder, then a linear policy head and a linear value head, initialised
      orthogonally with gains 0.01 and sqrt(2) (so the first policy is close to uniform).
      Cheaper per update, but it learns more slowly (with the bfs-oracle reward, and with goal
      proximity: data/diagnostics/navigation/single_piece/policyheads/), so it is not the default.

    With ``shared_encoder=True`` (default, as in the authors' code) actor and critic share the
    encoder, which halves the cost of an update; ``False`` gives each its own.
    Vector states: separate actor and critic MLPs, hidden 256-256, tanh, and a Gaussian policy
    with a state-independent log std. Observation normalisation, if on, happens inside.
    """

    def __init__(
        self,
        state_shape: tuple[int, ...],
        action_space: gym.Space,
        encoder: str = "spatial",
        shared_encoder: bool = True,
        normalize_obs: bool = False,
        heads: str = "paper",
    ) -> None:
        super().__init__()
        if heads not in POLICY_HEADS:
            raise ValueError(f"unknown policy heads {heads!r}; expected one of {list(POLICY_HEADS)}")
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        out = int(action_space.n) if self.discrete else int(np.prod(action_space.shape))
        self.normalize_obs = normalize_obs
        self.obs_rms = RunningMeanStd(state_shape)
        self.grid = len(state_shape) == 3
        if self.grid:

            def make_encoder() -> nn.Module:
                return _GridFeatures(state_shape, encoder, hidden=64 if heads == "code" else 0)

            self.actor_encoder = make_encoder()
            self.critic_encoder = self.actor_encoder if shared_encoder else make_encoder()
            features, activation = self.actor_encoder.features, nn.ReLU
            hidden = () if heads == "code" else (64, 64)
        else:
            features, hidden, activation = state_shape[0], (256, 256), nn.Tanh
        self.actor = _mlp((features, *hidden, out), activation)
        self.critic = _mlp((features, *hidden, 1), activation)
        if self.grid and heads == "code":
            _orthogonal_(self.actor[-1], gain=0.01)
            _orthogonal_(self.critic[-1], gain=float(np.sqrt(2)))
        if not self.discrete:
            self.log_std = nn.Parameter(torch.zeros(out))

    def _inputs(self, states: torch.Tensor) -> torch.Tensor:
        return self.obs_rms.normalize(states.float()) if self.normalize_obs else states

    def _features(self, states: torch.Tensor, critic: bool) -> torch.Tensor:
        x = self._inputs(states)
        if not self.grid:
            return x.float()
        encoder = self.critic_encoder if critic else self.actor_encoder
        return encoder(x)

    def _distribution(self, features: torch.Tensor) -> Distribution:
        logits = self.actor(features).float()
        if self.discrete:
            return Categorical(logits=logits)
        return Normal(logits, self.log_std.exp().expand_as(logits))

    def distribution(self, states: torch.Tensor) -> Distribution:
        """pi(.|s) for states (B, *state_shape)."""
        return self._distribution(self._features(states, critic=False))

    def value(self, states: torch.Tensor) -> torch.Tensor:
        """V(s), (B,)."""
        return self.critic(self._features(states, critic=True)).float().squeeze(-1)

    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions and their log-probabilities for states (B, *state_shape)."""
        dist = self.distribution(states)
        if deterministic:
            actions = dist.probs.argmax(-1) if self.discrete else dist.mean
        else:
            actions = dist.sample()
        return actions, self._log_prob(dist, actions)

    def act_with_value(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sampled actions, their log-probabilities and V(s) for states (B, *state_shape); a shared
        encoder runs once for both heads."""
        actor_features = self._features(states, critic=False)
        shared = self.grid and self.critic_encoder is self.actor_encoder
        critic_features = actor_features if shared else self._features(states, critic=True)
        dist = self._distribution(actor_features)
        actions = dist.sample()
        return actions, self._log_prob(dist, actions), self.critic(critic_features).float().squeeze(-1)

    def _log_prob(self, dist: Distribution, actions: torch.Tensor) -> torch.Tensor:
        log_prob = dist.log_prob(actions)
        return log_prob if self.discrete else log_prob.sum(-1)

    def evaluate(self, states: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """log pi(a|s), entropy and V(s) for a minibatch, each (B,)."""
        actor_features = self._features(states, critic=False)
        shared = self.grid and self.critic_encoder is self.actor_encoder
        critic_features = actor_features if shared else self._features(states, critic=True)
        dist = self._distribution(actor_features)
        entropy = dist.entropy() if self.discrete else dist.entropy().sum(-1)
        value = self.critic(critic_features).float().squeeze(-1)
        return self._log_prob(dist, actions), entropy, value


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimates and returns, all arrays (T, N).

    ``next_values[t]`` is V of the true next state s_{t+1} (the final observation where an
    episode ended). A terminated step does not bootstrap (the goal is reached: nothing follows);
    a truncated one does (the time limit is not part of the task). ``dones`` = terminated or
    truncated stops the advantage from flowing across episodes.
    """
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    not_terminated, not_done = 1.0 - terminated.float(), 1.0 - dones.float()
    for t in reversed(range(len(rewards))):  # a loop over time, vectorised over environments
        delta = rewards[t] + gamma * not_terminated[t] * next_values[t] - values[t]
        running = delta + gamma * gae_lambda * not_done[t] * running
        advantages[t] = running
    return advantages, advantages + values


def _minibatch_loss(
    model: ActorCritic,
    batch: dict[str, torch.Tensor],
    idx: torch.Tensor,
    advantages: torch.Tensor,
    config: PPOConfig,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """The PPO loss on the samples ``idx`` (summed, not averaged) and its parts (summed)."""
    log_probs, entropy, values = model.evaluate(batch["states"][idx], batch["actions"][idx])
    log_ratio = log_probs - batch["log_probs"][idx]
    ratio = log_ratio.exp()
    clipped = ratio.clamp(1 - config.clip_coef, 1 + config.clip_coef)
    policy_loss = -torch.min(ratio * advantages, clipped * advantages)
    returns, old_values = batch["returns"][idx], batch["values"][idx]
    value_loss = (values - returns) ** 2
    if config.clip_value:
        clipped_values = old_values + (values - old_values).clamp(-config.clip_coef, config.clip_coef)
        value_loss = torch.max(value_loss, (clipped_values - returns) ** 2)
    value_loss = 0.5 * value_loss
    loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * entropy
    with torch.no_grad():
        parts = {
            "policy": policy_loss.sum(),
            "value": value_loss.sum(),
            "entropy": entropy.sum(),
            "approx_kl": ((ratio - 1) - log_ratio).sum(),
            "clip_fraction": ((ratio - 1).abs() > config.clip_coef).float().sum(),
        }
    return loss.sum(), parts


def ppo_update(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    batch: dict[str, torch.Tensor],
    config: PPOConfig,
    generator: torch.Generator,
    microbatch: int = 256,
) -> dict[str, float]:
    """``config.epochs`` passes of minibatch PPO over ``batch`` (flat tensors: states, actions,
    log_probs, advantages, returns, values). Returns mean losses, keyed ``losses/...``, with the
    approximate KL of the first minibatch before any step (~0: the batch is this policy's own)
    and the explained variance of the returns by the values before the update (as CleanRL logs).

    Each minibatch's gradient is accumulated over slices of ``microbatch`` samples: the same
    gradient as one pass (up to rounding), but small slices stay in the CPU cache, which makes a
    CNN update faster. ``microbatch`` changes speed, not the algorithm.
    """
    if config.advantage_scope not in ADVANTAGE_SCOPES:
        raise ValueError(f"unknown advantage_scope {config.advantage_scope!r}; expected one of {ADVANTAGE_SCOPES}")
    size = len(batch["advantages"])
    minibatch = size // config.minibatches
    per_minibatch = config.normalize_advantages and config.advantage_scope == "minibatch"
    if config.normalize_advantages and config.advantage_scope == "rollout":
        advantages = batch["advantages"]
        batch = {**batch, "advantages": (advantages - advantages.mean()) / (advantages.std() + 1e-8)}
    totals = dict.fromkeys(("policy", "value", "entropy", "approx_kl", "clip_fraction"), 0.0)
    first_minibatch_kl = None  # before any step: ~0 when the batch came from this very policy
    for _ in range(config.epochs):
        order = torch.randperm(size, generator=generator).to(batch["advantages"].device)  # CPU draws, any device
        for start in range(0, minibatch * config.minibatches, minibatch):
            idx = order[start : start + minibatch]
            advantages = batch["advantages"][idx]
            if per_minibatch:  # over the whole minibatch, before slicing
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
            optimizer.zero_grad(set_to_none=True)
            for s in range(0, minibatch, microbatch):
                part = slice(s, s + microbatch)
                loss, parts = _minibatch_loss(model, batch, idx[part], advantages[part], config)
                (loss / minibatch).backward()
                for name, value in parts.items():
                    totals[name] += value.item()
            if first_minibatch_kl is None:
                first_minibatch_kl = totals["approx_kl"] / minibatch
            nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm)
            optimizer.step()
    samples = config.epochs * minibatch * config.minibatches
    returns = batch["returns"].float()
    residual_var = (returns - batch["values"].float()).var()
    explained_variance = (1.0 - residual_var / returns.var()).item() if returns.var() > 0 else float("nan")
    return {
        **{f"losses/{name}": value / samples for name, value in totals.items()},
        "losses/first_minibatch_kl": first_minibatch_kl,
        "losses/explained_variance": explained_variance,  # of the returns by the values before the update
    }
