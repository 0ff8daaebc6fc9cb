"""The parts of DDPG + hindsight relabelling (HER) that ``goalgail.py``'s two trainers share
(GoalGAIL and ``train_ddpg_her``; the settings and the loop: that module's docstring).

- goals, read, replaced and tested on the task's own states: ``relabel`` (HER's future goal),
  ``reached`` (the task's success test), the success reward and the critic's targets;
- ``EpisodeReplay``: finished episodes, each transition knowing where its episode ends, so that a
  future step of the same episode can be drawn;
- the networks: ``DeterministicActor`` mu(s), ``Critic`` Q(s, a), OpenAI baselines' HER
  ``StateNormalizer``, and the behaviour policy ``Explorer``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from goalprox_tutorial.config import DDPGConfig, TrainConfig
from goalprox_tutorial.devices import device_of
from goalprox_tutorial.ppo import RunningMeanStd
from goalprox_tutorial.tasks import get_task
from goalprox_tutorial.tasks.fetch import SUCCESS_DISTANCE as FETCH_SUCCESS
from goalprox_tutorial.tasks.hand import ROTATION_THRESHOLD
from goalprox_tutorial.tasks.maze2d import SUCCESS_DISTANCE as MAZE_SUCCESS

GOAL_TASKS = ("maze2d", "fetch_push", "fetch_pick", "hand_rotate")  # the tasks relabel and reached know
BLOCK_QUAT, GOAL_QUAT = slice(57, 61), slice(64, 68)  # HAND's state (hand.STATE_LAYOUT)

# --- goals: read, replaced and tested on the task's states --------------------------------------


def relabel(task: str, states: torch.Tensor, futures: torch.Tensor) -> torch.Tensor:
    """``states`` (B, d) with their goal replaced by the goal achieved in ``futures`` (B, d), a later
    state of the same episode. MAZE2D: the goal (4:6) becomes the future ball position (0:2).
    FETCH: goal - object (0:3) becomes future object - object, which is
    (goal - object) - (goal - future object) since the goal is fixed within an episode.
    HAND ROTATE: the goal's quaternion becomes the future block's."""
    states = states.clone()
    if task == "maze2d":
        states[:, 4:6] = futures[:, 0:2]
    elif task == "hand_rotate":
        states[:, GOAL_QUAT] = futures[:, BLOCK_QUAT]
    else:
        states[:, 0:3] = states[:, 0:3] - futures[:, 0:3]
    return states


def reached(task: str, states: torch.Tensor) -> torch.Tensor:
    """The task's success test on states (B, d) against the goal they hold: (B,) float 0/1."""
    if task == "maze2d":
        return (torch.linalg.norm(states[:, 0:2] - states[:, 4:6], dim=1) <= MAZE_SUCCESS).float()
    if task == "hand_rotate":  # hand.rotation_error: the angle of block * conj(goal)
        cosine = (states[:, BLOCK_QUAT] * states[:, GOAL_QUAT]).sum(1).clamp(-1.0, 1.0)
        return (2.0 * torch.arccos(cosine) < ROTATION_THRESHOLD).float()
    return (torch.linalg.norm(states[:, 0:3], dim=1) < FETCH_SUCCESS).float()


def success_targets(task: str, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """DDPG + HER's reward for sampled transitions (``EpisodeReplay.sample``'s batch of B): reached(s')
    on their (possibly relabelled) goal, and whether the target bootstraps from s' (float (B,) each):
    not where the episode terminated, nor where the goal is reached (that ends the goal's episode)."""
    success = reached(task, batch["next_states"])
    return success, ((~batch["terminated"]) & (success == 0)).float()


def critic_targets(
    rewards: torch.Tensor, continuing: torch.Tensor, next_q: torch.Tensor, gamma: float, clip: bool
) -> torch.Tensor:
    """The critic's targets r + gamma * continuing * Q'(s', mu'(s')) (B,), clipped to [0, 1] if ``clip``:
    the range of Q of reached(s'), which ends the goal's episode (OpenAI baselines' HER clips its
    targets to its Q's range in the same way, so that an overestimate cannot feed on itself)."""
    targets = rewards + gamma * continuing * next_q
    return targets.clamp(0.0, 1.0) if clip else targets


# --- replay of whole episodes ------------------------------------------------------------------


class EpisodeReplay:
    """The last ``capacity`` transitions of finished episodes, added an episode at a time, each
    knowing where its episode ends, so that a future step of the same episode can be drawn; on
    ``device``, its random draws the CPU generator's."""

    def __init__(self, capacity: int, state_dim: int, action_dim: int, device: torch.device | str = "cpu") -> None:
        self.capacity, self.count = capacity, 0  # count: transitions ever added
        self.states = torch.zeros(capacity, state_dim, device=device)
        self.next_states = torch.zeros(capacity, state_dim, device=device)
        self.actions = torch.zeros(capacity, action_dim, device=device)
        self.terminated = torch.zeros(capacity, dtype=torch.bool, device=device)
        self.end = torch.zeros(capacity, dtype=torch.long, device=device)  # absolute index of the episode's last step
        self.episode_starts: list[int] = []  # absolute index of each added episode's first step

    def __len__(self) -> int:
        return min(self.count, self.capacity)

    def add_episode(self, states, actions, next_states, terminated) -> None:
        """One finished episode, time-ordered: states, next_states (T, d), actions (T, a), terminated (T,)."""
        length = len(states)
        if length > self.capacity:
            raise ValueError(f"an episode of {length} steps does not fit a replay of {self.capacity}")
        index = torch.arange(self.count, self.count + length, device=self.end.device)
        slots = index % self.capacity
        self.states[slots], self.next_states[slots] = states.float(), next_states.float()
        self.actions[slots], self.terminated[slots] = actions.float(), terminated
        self.end[slots] = self.count + length - 1
        self.episode_starts.append(self.count)
        self.count += length

    def recent(self, episodes: int) -> torch.Tensor:
        """Absolute indices of the transitions of the last ``episodes`` finished episodes."""
        start = self.episode_starts[-episodes] if len(self.episode_starts) >= episodes else self.episode_starts[0]
        return torch.arange(max(start, self.count - len(self)), self.count)

    def sample(
        self, index: torch.Tensor, task: str, relabel_probability: float, generator: torch.Generator
    ) -> dict[str, torch.Tensor]:
        """The transitions at absolute ``index`` (B,), each relabelled with probability
        ``relabel_probability`` by the goal achieved at a uniformly drawn step from it to its
        episode's end (that step's next state)."""
        device = self.end.device
        index = index.to(device)
        slots = index % self.capacity
        end = self.end[slots]
        offsets = (torch.rand(len(index), generator=generator).to(device) * (end - index + 1)).long()
        futures = self.next_states[(index + offsets) % self.capacity]
        relabelled = (torch.rand(len(index), generator=generator) < relabel_probability).to(device)
        states, next_states = self.states[slots], self.next_states[slots]
        new_states, new_next = relabel(task, states, futures), relabel(task, next_states, futures)
        choose = relabelled[:, None]
        return {
            "states": torch.where(choose, new_states, states),
            "next_states": torch.where(choose, new_next, next_states),
            "actions": self.actions[slots],
            "terminated": self.terminated[slots],
        }


# --- networks -----------------------------------------------------------------------------------


GOALGAIL_NETWORKS = DDPGConfig()  # two tanh layers of 256, no state normalisation


def mlp(inputs: int, outputs: int, hidden: int, layers: int, activation: str, orthogonal: bool) -> nn.Sequential:
    """``layers`` hidden layers of ``hidden`` units (tanh or relu), then a linear output; the hidden
    layers orthogonally initialised (gain sqrt 2) if ``orthogonal``."""
    sizes = [inputs] + [hidden] * layers
    act = {"tanh": nn.Tanh, "relu": nn.ReLU}[activation]
    modules: list[nn.Module] = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        modules += [nn.Linear(n_in, n_out), act()]
    modules.append(nn.Linear(sizes[-1], outputs))
    if orthogonal:
        for layer in modules[:-1:2]:  # the hidden layers
            nn.init.orthogonal_(layer.weight, gain=np.sqrt(2))
            nn.init.zeros_(layer.bias)
    return nn.Sequential(*modules)


class StateNormalizer(RunningMeanStd):
    """(s - mean) / std clipped to [-5, 5], the statistics running over every state passed to
    ``update`` (std at least 0.01), as OpenAI baselines' HER normalises its inputs."""

    def __init__(self, state_dim: int) -> None:
        super().__init__((state_dim,))

    @property
    def std(self) -> torch.Tensor:
        return self.var.float().clamp(min=1e-4).sqrt()

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return ((states - self.mean.float()) / self.std).clamp(-5.0, 5.0)


def state_normalizer(state_dim: int, settings: DDPGConfig) -> nn.Module:
    """A ``StateNormalizer`` if ``settings.normalize_obs``, else the identity."""
    return StateNormalizer(state_dim) if settings.normalize_obs else nn.Identity()


class DeterministicActor(nn.Module):
    """mu(s) in [-1, 1]^a for states (B, d); ``act`` plays it (the evaluation interface)."""

    def __init__(self, state_dim: int, action_dim: int, settings: DDPGConfig = GOALGAIL_NETWORKS) -> None:
        super().__init__()
        self.normalizer = state_normalizer(state_dim, settings)
        self.net = mlp(state_dim, action_dim, 256, settings.hidden_layers, settings.activation, orthogonal=True)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(self.normalizer(states.float())))

    @torch.no_grad()
    def act(self, states: torch.Tensor, deterministic: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        actions = self(states)
        return actions, torch.zeros(len(actions), device=actions.device)


def ddpg_actor(config: TrainConfig) -> DeterministicActor:
    """A fresh actor of a GoalGAIL or DDPG + HER run of ``config`` (its task's sizes, its method's settings)."""
    spec = get_task(config.task)
    settings = config.goalgail if config.method == "goalgail" else config.her
    return DeterministicActor(spec.state_shape[0], spec.num_actions, settings)


class Critic(nn.Module):
    """Q(s, a) for states (B, d) and actions (B, a): (B,)."""

    def __init__(self, state_dim: int, action_dim: int, settings: DDPGConfig = GOALGAIL_NETWORKS) -> None:
        super().__init__()
        self.normalizer = state_normalizer(state_dim, settings)
        self.net = mlp(state_dim + action_dim, 1, 256, settings.hidden_layers, settings.activation, orthogonal=True)

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([self.normalizer(states), actions], 1))[:, 0]


@dataclass
class Explorer:
    """The behaviour policy: uniform random for the first ``random_steps`` environment steps, then
    per copy uniform with probability ``random_probability``, else mu(s) + N(0, noise^2), clipped."""

    actor: DeterministicActor
    random_steps: int
    random_probability: float
    noise: float
    steps: int = 0

    @property
    def device(self) -> torch.device:
        """Where it acts (``devices.device_of``): its actor's device."""
        return device_of(self.actor)

    @torch.no_grad()
    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        actions = self.actor(states)
        uniform = torch.rand_like(actions) * 2 - 1
        if self.steps < self.random_steps:
            actions = uniform
        else:
            noisy = (actions + self.noise * torch.randn_like(actions)).clamp(-1, 1)
            random = torch.rand(len(actions), device=actions.device) < self.random_probability
            actions = torch.where(random[:, None], uniform, noisy)
        self.steps += len(states)
        return actions, torch.zeros(len(actions), device=actions.device)
