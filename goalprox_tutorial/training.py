"""Algorithm 1 of the paper as one training routine, for every reward source.

Introduced in ``notebooks/03_online_training.ipynb``.

    pretrain the reward source offline (goal proximity: Eq. 1 on the demonstrations)
    repeat:
        roll out the policy in the batched environment        -> ``collect_rollout``
        reward every transition                                -> ``RewardSource.rewards``
        update the policy with PPO                             -> ``ppo.ppo_update``
        update the reward source from expert and agent states  -> ``RewardSource.update``

The reward source is the only thing that differs between goal proximity and the adversarial
baselines (GAIfO-s, GAIfO, GAIL: ``baselines/discriminators.py``), so ``train`` is written once.
BC, BCO and SQIL do not use PPO; ``train`` hands them to their own trainers in ``baselines/``.
``TrainConfig`` holds every setting; ``TrainConfig.paper`` gives Tables 2-3, ``TrainConfig.fast``
a few-minute version for notebooks and tests.
"""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import datetime
import io
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from goalprox_tutorial.artifacts import atomic_write, provenance
from goalprox_tutorial.demos import Demonstrations, load_demos
from goalprox_tutorial.evaluation import Policy, goal_completion
from goalprox_tutorial.experts import distances_from_states
from goalprox_tutorial.ppo import ActorCritic, PPOConfig, RunningMeanStd, compute_gae, ppo_update
from goalprox_tutorial.proximity import (
    ProximityEnsemble,
    ensemble_stats,
    expert_states_and_labels,
    online_loss,
    pretrain_offline,
    proximity_rewards,
)
from goalprox_tutorial.tasks import get_task, make_env
from goalprox_tutorial.tasks.navigation import validate_coverage

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
# The authors' logged "goal completion": mean success of the last 100 training episodes (stochastic
# policy). Logged as ``train_goal_completion`` beside the fixed-seed evaluation's ``goal_completion``.
TRAIN_WINDOW = 100
DISCRIMINATOR_METHODS = ("gaifo-s", "gaifo", "gail")  # reward sources in baselines/discriminators.py
PPO_METHODS = ("goalprox", *DISCRIMINATOR_METHODS, "bfs-oracle")
METHODS = (*PPO_METHODS, "bc", "bco", "sqil")  # the last three have their own trainers in baselines/
AGENT_DATA = ("acted", "episodes")  # TrainConfig.agent_data

# Tables 2 and 3 for the tasks other than NAVIGATION, whose settings are TrainConfig's defaults.
# PPO: Table 2's 3e-4 (NAVIGATION keeps the authors' 1e-3, see PPOConfig), 10 epochs x 32
# minibatches, entropy 0.001, state normalisation on. Proximity: batch 128, 4,096 expert and
# agent states per online update (authors' code), lambda 0.001 on FETCH; discriminators: batch
# 128. The default setting is the paper's main one (Figure 5): MAZE2D 50%, FETCH noise 1.75.
# FETCH evaluates every 20 updates (81,920 steps) instead of 10: it is physics-bound here, and one
# evaluation (200 + 200 episodes of up to 60 steps) costs ~20 s, a third of a run at interval 10.
# FETCH's PPO learning rate is the authors' code's 1e-3 (as NAVIGATION's), not Table 2's 3e-4:
# measured on FETCH PUSH 1.75x, seed 0, goalprox with 3e-4 reached 0.06 at 164k steps and then
# collapsed to 0.000 at 1M; with 1e-3 it reached 0.88 at 328k (data/diagnostics/fetch_push/).
_CONTINUOUS = {
    "normalize_obs": True, "proximity_batch_size": 128, "online_samples": 4096, "discriminator_batch_size": 128,
    "ppo": {"learning_rate": 3e-4, "epochs": 10, "minibatches": 32, "entropy_coef": 0.001},
}
_FETCH = {
    **_CONTINUOUS, "noise": 1.75, "uncertainty_coef": 0.001, "eval_interval": 20,
    "ppo": {**_CONTINUOUS["ppo"], "learning_rate": 1e-3},
}
TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    "maze2d": {**_CONTINUOUS, "coverage": 0.5},
    "fetch_push": _FETCH,
    "fetch_pick": _FETCH,
}


# The authors' public code (``goal_prox/main.py --alg dpf``, defaults of ``rl-toolkit/rlf/args.py``,
# ``goal_prox/method/prox_func.py``) where it differs from this package's defaults, each piece a
# field of its own: ``TrainConfig.for_task(task, preset="authors")``, ``train --preset authors``.
# Runs with a preset are the variant ``<method>+<preset>`` in the results layout. The preset is
# NAVIGATION's protocol (its 100-step episodes); other tasks refuse it.
PRESET_TASKS = {"authors": ("navigation",)}
PRESETS: dict[str, dict[str, Any]] = {
    "authors": {
        "max_steps": 100,  # fourrooms.py: max_steps=100 (Table 1: 50); evaluation stays at Table 1's 50
        "agent_data": "episodes",  # finished agent episodes with their final state s_T, all labelled 0
        "agent_buffer_size": 10_000,
        "agent_sample_replacement": False,
        "proximity_update_first": True,  # module order [ProxFunc, PPO]
        "proximity_head": "code",
        "policy_heads": "code",
        "uncertainty_unbiased": True,
        "ppo": {"bootstrap_truncation": False, "advantage_scope": "rollout"},
    },
}


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a training run. Defaults: NAVIGATION, Tables 2 and 3 of the paper."""

    # what to learn
    task: str = "navigation"
    method: str = "goalprox"
    coverage: float = 0.25  # NAVIGATION, MAZE2D: of the demonstrations; training and evaluation use 1.0
    noise: float = 1.0  # FETCH: factor of the training and evaluation episodes; demonstrations use 1.0
    demos: str = ""  # demonstration directory; "" = data/demos/<task>_<setting of the demonstrations>
    seed: int = 0
    total_steps: int = 2_000_000  # environment steps
    # PPO's learning rate decays linearly to 0 over this many steps (0 = over total_steps). The
    # paper's runs are 5M steps long (authors' code: --num-env-steps 5e6), so a shorter run here is
    # the first part of the paper's run: at 2M steps its learning rate is still 60%.
    lr_schedule_steps: int = 5_000_000
    variant: str = ""  # a named variant of the method, e.g. "authors": results go to <method>+<variant>
    max_steps: int = 50  # training episode length (Table 1; the authors' code used 100)
    eval_max_steps: int = 0  # evaluation episode length; 0 = the task's Table 1 length (like for like)
    # rollouts (Table 2: 4,096 transitions per update)
    num_envs: int = 32
    num_steps: int = 128
    # policy (Table 2, appendix F.2)
    encoder: str = "spatial"  # "spatial" = the authors' CNN (7x7x64), "strided" = F.2 as written
    shared_encoder: bool = True
    policy_heads: str = "paper"  # "paper": F.2 (two FC 64 per head); "code": the authors' (FC 64 + linear heads)
    normalize_obs: bool = False  # Table 2: off for NAVIGATION
    ppo: PPOConfig = field(default_factory=PPOConfig)
    # goal proximity (Table 3)
    ensemble_size: int = 5
    proximity_encoder: str = "spatial"
    proximity_head: str = "paper"  # "paper": F.2 (grid: 64 ReLU); "code": the authors' (grid: 64 ReLU, 64 tanh, 64 tanh)
    proximity_lr: float = 1e-3
    proximity_batch_size: int = 32
    pretrain_epochs: int = 5
    online_samples: int = 128  # expert and agent states per online update (authors' code)
    agent_buffer_size: int = 4096  # Table 3; the authors' code kept 10,000
    # Eq. 2's agent data: "acted" = every state the agent acted in, from each rollout; "episodes" =
    # whole finished episodes including their final state s_T, all labelled 0 (authors' prox_func.py)
    agent_data: str = "acted"
    agent_sample_replacement: bool = True  # the authors drew agent states without replacement
    proximity_update_first: bool = False  # update the reward source before rewarding the rollout (authors)
    # authors' code: agent states after an episode's first success stay out of the buffer (matters
    # on MAZE2D only: its episodes go on at the goal; the other tasks end there). The
    # discriminators of the baselines get the same agent data.
    cut_agent_at_goal: bool = True
    delta: float = 0.95
    label_kind: str = "exp"  # "exp" or "linear"
    uncertainty_coef: float = 0.01  # lambda; 0.001 for FETCH
    clip_proximity: bool = True  # clip the ensemble mean to [0, 1] in the reward (Eq. 5, authors' code)
    uncertainty_unbiased: bool = False  # U as the unbiased std over members (authors' code: torch.std)
    normalize_rewards: bool = True  # by the running std of the discounted return (F.3)
    # adversarial baselines GAIfO-s, GAIfO, GAIL (Table 3: baselines lr 1e-4, batch 32 on NAVIGATION)
    discriminator_lr: float = 1e-4
    discriminator_batch_size: int = 32  # agent transitions per step, with as many expert ones
    spectral_norm: bool = False  # on every discriminator layer (Figure 10)
    # BC and the policy step of BCO (F.3: 80/20 split, trained until the validation loss stops falling)
    bc_lr: float = 3e-4
    bc_batch_size: int = 32
    bc_validation_fraction: float = 0.2  # of the trajectories
    bc_patience: int = 5  # epochs without a lower validation loss before stopping
    bc_max_epochs: int = 200
    # BCO(alpha) (Torabi et al. 2018): random-policy steps, then rounds of alpha * bco_pre_steps
    bco_pre_steps: int = 200_000
    bco_alpha: float = 0.2  # 40k steps per round: about one PPO evaluation interval
    bco_inverse_lr: float = 1e-3
    bco_inverse_batch_size: int = 256
    # SQIL (Reddy et al. 2020): one update per batched step of the num_envs environments
    sqil_lr: float = 3e-4
    sqil_batch_size: int = 128  # half expert, half agent: 4 samples per env step, as PPO's 4 epochs
    sqil_temperature: float = 0.1  # of the soft Bellman backup and the Boltzmann policy
    sqil_buffer_size: int = 100_000  # agent transitions, FIFO
    sqil_target_tau: float = 0.005  # Polyak averaging of the target network, per update
    # evaluation
    eval_interval: int = 10  # policy updates between evaluations
    eval_episodes: int = 200
    # compute
    precision: str = "fp32"  # "bf16" runs the networks under bfloat16 autocast (fast on AMX CPUs)
    torch_threads: int = 0  # 0 = one per CPU core

    @classmethod
    def paper(cls, **overrides: Any) -> TrainConfig:
        """Tables 2-3 for NAVIGATION (the defaults), with ``overrides``."""
        return cls(**overrides)

    @classmethod
    def for_task(
        cls, task: str, ppo: dict[str, Any] | None = None, preset: str = "", **overrides: Any
    ) -> TrainConfig:
        """Tables 2-3 for ``task`` (its episode length, ``TASK_DEFAULTS`` over the NAVIGATION
        defaults), then a ``preset`` of ``PRESETS`` (which names the variant), then ``overrides``;
        ``ppo`` overrides single PPO fields."""
        spec = get_task(task)
        if preset and preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
        if preset and task not in PRESET_TASKS[preset]:
            raise ValueError(f"preset {preset!r} is defined for {PRESET_TASKS[preset]}, not {task!r}")
        chosen = PRESETS.get(preset, {})
        task_settings = TASK_DEFAULTS.get(task, {})
        settings = {
            "max_steps": spec.default_max_steps, **task_settings, **chosen, "variant": preset, **overrides,
        }
        settings.pop("ppo", None)
        ppo_settings = {**task_settings.get("ppo", {}), **chosen.get("ppo", {}), **(ppo or {})}
        return cls(task=task, ppo=PPOConfig(**ppo_settings), **settings)

    @classmethod
    def fast(cls, **overrides: Any) -> TrainConfig:
        """A few minutes on 2 CPU cores: the first 300k steps of a full run (the same 5M-step
        learning-rate schedule), with smaller evaluations."""
        settings = {"total_steps": 300_000, "eval_interval": 6, "eval_episodes": 100} | overrides
        return cls(**settings)

    @property
    def knob(self) -> str:
        """The task's generalisation setting: "coverage" or "noise"."""
        return get_task(self.task).knob

    @property
    def setting(self) -> str:
        """The run's setting as the results layout names it: ``"cov0.25"`` or ``"noise1.75"``."""
        return f"cov{self.coverage}" if self.knob == "coverage" else f"noise{self.noise}"

    @property
    def method_name(self) -> str:
        """The method as the results layout names it: ``"goalprox"``, or ``"goalprox+authors"``
        for a variant."""
        return f"{self.method}+{self.variant}" if self.variant else self.method

    def env_params(self, evaluation: bool = False) -> dict[str, Any]:
        """Parameters of the training (or ``evaluation``) environments: every start/goal cell
        (coverage 1.0) on NAVIGATION and MAZE2D, the run's noise factor on FETCH; evaluation
        episodes last ``eval_max_steps`` (default: the task's Table 1 length)."""
        knob = {"coverage": 1.0} if self.knob == "coverage" else {"noise": self.noise}
        max_steps = self.max_steps
        if evaluation:
            max_steps = self.eval_max_steps or get_task(self.task).default_max_steps
        return {"max_steps": max_steps, **knob}

    def demos_path(self) -> Path:
        if self.demos:
            return Path(self.demos)
        setting = f"cov{self.coverage}" if self.knob == "coverage" else "noise1.0"
        return PACKAGE_ROOT / "data" / "demos" / f"{self.task}_{setting}"

    def validate(self) -> None:
        get_task(self.task)
        validate_coverage(self.coverage)
        if not self.noise > 0:
            raise ValueError(f"noise must be a positive factor, got {self.noise}")
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; expected one of {list(METHODS)}")
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if self.agent_data not in AGENT_DATA:
            raise ValueError(f"unknown agent_data {self.agent_data!r}; expected one of {AGENT_DATA}")
        if self.total_steps < self.num_envs * self.num_steps:
            raise ValueError(
                f"total_steps={self.total_steps} is less than one rollout "
                f"({self.num_envs} envs x {self.num_steps} steps)"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# --- rollouts ---------------------------------------------------------------------------------


@dataclass
class Rollout:
    """``num_steps`` transitions of ``num_envs`` environments, time-major.

    states (T, N, *state) are the states the policy acted in. The true next state of step t is
    ``states[t + 1]``, except where the episode ended (``dones[t]``): there it is the final
    observation, ``final_states[k]`` for ``final_index[k] = (t, n)``; after the last step it is
    ``last_states`` (N, *state). ``after_goal`` marks the states whose episode had already been
    at its goal (only on MAZE2D, where episodes go on after the goal is reached).
    """

    states: torch.Tensor
    actions: torch.Tensor  # (T, N) discrete, (T, N, action_dim) continuous
    log_probs: torch.Tensor  # (T, N)
    terminated: torch.Tensor  # (T, N) bool: goal reached
    truncated: torch.Tensor  # (T, N) bool: time limit
    final_states: torch.Tensor  # (D, *state)
    final_index: torch.Tensor  # (D, 2) long
    last_states: torch.Tensor  # (N, *state)
    after_goal: torch.Tensor  # (T, N) bool: the episode had been at its goal before s_t
    values: torch.Tensor | None = None  # (T, N) V(s_t) as the policy acted (``with_values``)

    @property
    def dones(self) -> torch.Tensor:
        return self.terminated | self.truncated

    def for_reward_learning(self, cut_at_goal: bool) -> torch.Tensor:
        """(T, N) bool: the transitions a learned reward trains on as agent data -- all of them,
        or with ``cut_at_goal`` only those before the episode's first success (authors' code)."""
        return ~self.after_goal if cut_at_goal else torch.ones_like(self.after_goal)

    def next_states(self) -> torch.Tensor:
        """The true s_{t+1} of every transition, (T, N, *state): never a reset observation, never
        another environment's state."""
        following = torch.cat([self.states[1:], self.last_states[None]])
        following[self.final_index[:, 0], self.final_index[:, 1]] = self.final_states
        return following

    @torch.no_grad()
    def next_values(self, value: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
        """V of the true s_{t+1} of every transition, (T, N), from the stored ``values``: only the
        final and last states, which the policy never acted in, go through ``value``."""
        if self.values is None:
            raise ValueError("the rollout was collected without values (collect_rollout(..., with_values=True))")
        following = torch.cat([self.values[1:], value(self.last_states)[None]])
        if len(self.final_states):
            following[self.final_index[:, 0], self.final_index[:, 1]] = value(self.final_states)
        return following

    def all_states(self) -> torch.Tensor:
        """Every state the rollout touched, (T*N + N + D, *state): what ``evaluate_states`` scores."""
        return torch.cat([self.states.flatten(0, 1), self.last_states, self.final_states])


@torch.no_grad()
def collect_rollout(
    env: Any, model: ActorCritic, obs: np.ndarray, num_steps: int, with_values: bool = False
) -> tuple[Rollout, np.ndarray]:
    """Play ``num_steps`` steps of the stochastic policy in every copy of ``env`` (a batched task
    env: ``Rollout.after_goal`` comes from its ``reached_goal``) from ``obs``. ``with_values``
    also keeps V(s_t) from the same forward pass (``model.act_with_value``).

    Returns the rollout and the observation to continue from.
    """
    states, actions, log_probs, terminated, truncated, after_goal = [], [], [], [], [], []
    finals, final_index, values = [], [], []
    for t in range(num_steps):
        obs_tensor = torch.as_tensor(obs)
        after_goal.append(torch.as_tensor(env.reached_goal.copy()))
        if with_values:
            action, log_prob, value = model.act_with_value(obs_tensor)
            values.append(value)
        else:
            action, log_prob = model.act(obs_tensor)
        obs, _, term, trunc, info = env.step(action.numpy())
        states.append(obs_tensor)
        actions.append(action)
        log_probs.append(log_prob)
        terminated.append(torch.as_tensor(term))
        truncated.append(torch.as_tensor(trunc))
        if "_final_obs" in info:
            ended = np.flatnonzero(info["_final_obs"])
            finals.append(torch.as_tensor(info["final_obs"][ended]))
            final_index.append(torch.as_tensor(np.stack([np.full(len(ended), t), ended], axis=1)))
    state_shape = obs.shape[1:]
    rollout = Rollout(
        states=torch.stack(states),
        actions=torch.stack(actions),
        log_probs=torch.stack(log_probs),
        terminated=torch.stack(terminated),
        truncated=torch.stack(truncated),
        final_states=torch.cat(finals) if finals else torch.zeros((0, *state_shape), dtype=torch.as_tensor(obs).dtype),
        final_index=torch.cat(final_index) if final_index else torch.zeros((0, 2), dtype=torch.long),
        last_states=torch.as_tensor(obs),
        after_goal=torch.stack(after_goal),
        values=torch.stack(values) if with_values else None,
    )
    return rollout, obs


@torch.no_grad()
def evaluate_states(
    fn: Callable[[torch.Tensor], torch.Tensor], rollout: Rollout, chunk: int = 256
) -> tuple[torch.Tensor, torch.Tensor]:
    """``fn`` on s_t and on the true s_{t+1} of every transition, in one batched sweep.

    ``fn`` maps states (B, *state) to (..., B) (e.g. V: (B,), the ensemble: (M, B)). Returns
    ``now`` and ``next``, each (..., T, N). Each state is scored once, in cache-sized chunks.
    """
    states = rollout.all_states()
    scores = torch.cat([fn(states[i : i + chunk]).float() for i in range(0, len(states), chunk)], dim=-1)
    steps, envs = rollout.actions.shape[:2]
    now = scores[..., : steps * envs].reshape(*scores.shape[:-1], steps, envs)
    following = torch.empty_like(now)
    following[..., :-1, :] = now[..., 1:, :]
    following[..., -1, :] = scores[..., steps * envs : steps * envs + envs]
    t, n = rollout.final_index[:, 0], rollout.final_index[:, 1]
    following[..., t, n] = scores[..., steps * envs + envs :]
    return now, following


# --- reward sources ---------------------------------------------------------------------------


class RewardSource:
    """What Algorithm 1 needs from a reward: offline pretraining, rewards for a rollout, and an
    online update from expert and agent states. Goal proximity and each discriminator baseline
    implement these three methods; the training loop never looks inside."""

    def pretrain(self) -> dict[str, float]:
        return {}

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """Rewards (T, N) for every transition, and statistics to log."""
        raise NotImplementedError

    def update(self, rollout: Rollout) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}


class StateBuffer:
    """FIFO buffer of the last ``capacity`` agent states (Table 3: 4,096), sampled uniformly."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.states: torch.Tensor | None = None  # allocated at the first ``add``
        self.size = 0
        self._next = 0

    def add(self, states: torch.Tensor) -> None:
        """Append states (B, *state), overwriting the oldest once full."""
        states = states[-self.capacity :]
        if not len(states):
            return
        if self.states is None:
            self.states = torch.zeros((self.capacity, *states.shape[1:]), dtype=states.dtype)
        slots = (self._next + torch.arange(len(states))) % self.capacity
        self.states[slots] = states
        self._next = int(slots[-1] + 1) % self.capacity
        self.size = min(self.size + len(states), self.capacity)

    def sample(self, count: int, generator: torch.Generator, replace: bool = True) -> torch.Tensor:
        """``count`` stored states (count, *state), drawn with or without replacement."""
        if self.states is None:
            raise RuntimeError("the buffer is empty")
        if not replace:
            if count > self.size:
                raise ValueError(f"cannot draw {count} states without replacement from {self.size}")
            return self.states[torch.randperm(self.size, generator=generator)[:count]]
        return self.states[torch.randint(self.size, (count,), generator=generator)]


class FinishedEpisodes:
    """The authors' agent data for Eq. 2: each environment's states are held until its episode
    ends, then the whole episode -- s_0 ... s_T, the final state included -- is released."""

    def __init__(self) -> None:
        self.pending: dict[int, list[torch.Tensor]] = {}  # env -> state chunks of its running episode

    def add(self, rollout: Rollout, kept: torch.Tensor) -> torch.Tensor:
        """The states (K, *state) of the episodes that ended in ``rollout``, episode by episode;
        states outside ``kept`` (T, N) are left out (and a final state whose last step is)."""
        finals = {(int(t), int(n)): k for k, (t, n) in enumerate(rollout.final_index.tolist())}
        steps, envs = rollout.dones.shape
        released = []
        for n in range(envs):  # a loop over envs and episode ends per rollout, not per step
            start = 0
            for t in torch.nonzero(rollout.dones[:, n]).flatten().tolist():
                chunk = rollout.states[start : t + 1, n][kept[start : t + 1, n]]
                final = rollout.final_states[finals[(t, n)]][None] if kept[t, n] else chunk[:0]
                released += [*self.pending.pop(n, []), chunk, final]
                start = t + 1
            if start < steps:
                self.pending.setdefault(n, []).append(rollout.states[start:, n][kept[start:, n]])
        if not released:
            return rollout.states[:0, 0]
        return torch.cat(released)


class GoalProximityReward(RewardSource):
    """The paper's reward source: a goal proximity ensemble trained on Eq. 1, then Eq. 2, giving
    the reward of Eq. 5.

    Agent states enter a FIFO buffer (``agent_buffer_size``); every agent state is labelled 0.
    Only states the agent acted in are added (not the final goal state of a successful episode,
    which the expert labels say is proximity 1), and, as in the authors' code, agent trajectories
    are cut at their first success: on MAZE2D, whose episodes go on at the goal, the states after
    the ball first reached it stay out of the buffer (``cut_agent_at_goal``).
    """

    def __init__(self, demos: Demonstrations, config: TrainConfig, generator: torch.Generator) -> None:
        self.config = config
        self.generator = generator
        states, labels = expert_states_and_labels(
            demos.without_actions(), config.delta, config.label_kind, horizon=config.max_steps
        )
        self.expert_states = torch.as_tensor(states)
        self.expert_labels = torch.as_tensor(labels)
        self.ensemble = ProximityEnsemble(
            demos.state_shape, config.ensemble_size, config.proximity_encoder, config.proximity_head
        )
        self.optimizer = torch.optim.Adam(self.ensemble.parameters(), lr=config.proximity_lr, fused=True)
        self.agent_buffer = StateBuffer(config.agent_buffer_size)
        self.episodes = FinishedEpisodes() if config.agent_data == "episodes" else None

    def pretrain(self) -> dict[str, float]:
        """Eq. 1 for ``pretrain_epochs`` epochs over the expert states."""
        losses = pretrain_offline(
            self.ensemble, self.optimizer, self.expert_states, self.expert_labels,
            self.config.pretrain_epochs, self.config.proximity_batch_size, self.generator,
        )
        steps_per_epoch = -(-len(self.expert_states) // self.config.proximity_batch_size)
        return {"proximity/pretrain_loss": float(np.mean(losses[-steps_per_epoch:]))}

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """Eq. 5 for every transition, evaluated on s_t and the true s_{t+1}."""
        now, following = evaluate_states(self.ensemble, rollout)  # each (M, T, N)
        unbiased = self.config.uncertainty_unbiased
        stats_now, stats_next = ensemble_stats(now, unbiased), ensemble_stats(following, unbiased)
        rewards = proximity_rewards(
            stats_now.mean, stats_next.mean, stats_next.std, self.config.uncertainty_coef, self.config.clip_proximity
        )
        return rewards, {
            "proximity/mean": stats_now.mean.mean().item(),
            "proximity/uncertainty": stats_next.std.mean().item(),
        }

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Eq. 2: one pass over ``online_samples`` expert and agent states in minibatches (none
        while the buffer is empty, or holds fewer than that when drawing without replacement)."""
        kept = rollout.for_reward_learning(self.config.cut_agent_at_goal)
        if self.episodes is not None:
            self.agent_buffer.add(self.episodes.add(rollout, kept))  # whole finished episodes
        else:
            self.agent_buffer.add(rollout.states[kept])  # (K, *state), time-major
        count, batch = self.config.online_samples, self.config.proximity_batch_size
        replace = self.config.agent_sample_replacement
        if self.agent_buffer.size < (1 if replace else count):
            return {}
        expert_idx = torch.randint(len(self.expert_states), (count,), generator=self.generator)
        agent_states = self.agent_buffer.sample(count, self.generator, replace)
        losses, expert_means, agent_means = [], [], []
        for start in range(0, count, batch):
            e = expert_idx[start : start + batch]
            expert_pred = self.ensemble(self.expert_states[e]).float()
            agent_pred = self.ensemble(agent_states[start : start + batch]).float()
            loss = online_loss(expert_pred, self.expert_labels[e], agent_pred)
            self._step(loss)
            losses.append(loss.item())
            expert_means.append(expert_pred.mean().item())
            agent_means.append(agent_pred.mean().item())
        return {
            "proximity/loss": float(np.mean(losses)),
            "proximity/expert_prediction": float(np.mean(expert_means)),
            "proximity/agent_prediction": float(np.mean(agent_means)),
        }

    def state_dict(self) -> dict[str, Any]:
        return {"ensemble": self.ensemble.state_dict()}


class BFSOracleReward(RewardSource):
    """A control, not an imitation method: the decrease in true BFS distance to the goal,
    (d(s) - d(s')) / 10, from the one-hot states. It tells how fast PPO and the network learn
    NAVIGATION with a perfect dense reward -- a ceiling for any learned reward."""

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        distance = lambda states: torch.as_tensor(distances_from_states(states.numpy())).float()  # noqa: E731
        now, following = evaluate_states(distance, rollout)
        return (now - following) / 10.0, {}


def make_reward_source(config: TrainConfig, demos: Demonstrations, generator: torch.Generator) -> RewardSource:
    if config.method == "goalprox":
        return GoalProximityReward(demos, config, generator)
    if config.method == "bfs-oracle":
        return BFSOracleReward()
    if config.method in DISCRIMINATOR_METHODS:
        from goalprox_tutorial.baselines.discriminators import DiscriminatorReward  # it imports this module

        return DiscriminatorReward(demos, config, generator)
    raise ValueError(f"unknown method {config.method!r}; expected one of {list(METHODS)}")


class ReturnNormalizer:
    """Divide rewards by the running std of each environment's discounted return (F.3).

    Per environment G <- gamma * G + r (reset to 0 after an episode ends); rewards are divided by
    sqrt(Var[G] + 1e-8), with no mean subtracted, so the sign of a reward is kept.
    """

    def __init__(self, num_envs: int, gamma: float) -> None:
        self.gamma = gamma
        self.returns = torch.zeros(num_envs, dtype=torch.float64)
        self.rms = RunningMeanStd(())

    def __call__(self, rewards: torch.Tensor, dones: torch.Tensor) -> torch.Tensor:
        """rewards, dones: (T, N). Returns normalised rewards (T, N)."""
        for t in range(len(rewards)):  # over time; vectorised over environments
            self.returns = self.returns * self.gamma + rewards[t].double()
            self.rms.update(self.returns)
            self.returns[dones[t]] = 0.0
        return (rewards / torch.sqrt(self.rms.var.float() + 1e-8)).float()


# --- the training loop ------------------------------------------------------------------------


@dataclass
class TrainResult:
    model: torch.nn.Module  # ActorCritic; sqil.SoftQNetwork for SQIL
    reward_source: RewardSource
    metrics: list[dict[str, float]]
    config: TrainConfig


def write_metrics(path: Path, metrics: list[dict[str, float]]) -> None:
    columns = list(dict.fromkeys(key for row in metrics for key in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns)
    writer.writeheader()
    writer.writerows(metrics)
    atomic_write(path, buffer.getvalue())


# --- a run: its files and its evaluations ------------------------------------------------------


@dataclass
class Run:
    """A run in progress (made by ``start_run``): its config, output directory (or None),
    precision context, random generator, provenance at the start, clock, and the metric rows
    logged so far. ``train`` and the baselines without PPO evaluate and finish through it."""

    config: TrainConfig
    out: Path | None
    autocast: contextlib.AbstractContextManager
    generator: torch.Generator
    started: dict[str, Any]
    start_time: float
    on_evaluation: Callable[[dict[str, float]], bool | None] | None
    metrics: list[dict[str, float]]

    def evaluate(self, policy: Policy, env_steps: int, logs: dict[str, float]) -> bool:
        """Goal completion of ``policy``, stochastic and deterministic, on the fixed evaluation
        episodes; logs a row, rewrites ``metrics.csv``, returns True if ``on_evaluation`` asks to stop."""
        env_params = self.config.env_params(evaluation=True)
        episodes, seed = self.config.eval_episodes, self.config.seed
        with self.autocast:
            stochastic = goal_completion(policy, self.config.task, env_params, episodes, False, seed)
            greedy = goal_completion(policy, self.config.task, env_params, episodes, True, seed)
        row = {
            "env_steps": env_steps,
            "wall_time_s": round(time.perf_counter() - self.start_time, 2),
            "goal_completion": stochastic,
            "goal_completion_deterministic": greedy,
            **logs,
        }
        self.metrics.append(row)
        if self.out is not None:
            write_metrics(self.out / "metrics.csv", self.metrics)
        return self.on_evaluation is not None and bool(self.on_evaluation(row))

    def finish(
        self, model: torch.nn.Module, checkpoint: dict[str, Any], reward_source: RewardSource | None = None
    ) -> TrainResult:
        """Write ``checkpoint.pt`` (``{"policy": model, **checkpoint, "config"}``, state dicts
        only) and ``final.json``; return the result."""
        result = TrainResult(model, reward_source or RewardSource(), self.metrics, self.config)
        if self.out is not None:
            buffer = io.BytesIO()
            torch.save({"policy": model.state_dict(), **checkpoint, "config": self.config.to_dict()}, buffer)
            atomic_write(self.out / "checkpoint.pt", buffer.getvalue())
            summary = final_summary(result, self.started)
            atomic_write(self.out / "final.json", json.dumps(summary, indent=2) + "\n")
        return result


def start_run(
    config: TrainConfig, out_dir: str | os.PathLike | None, command: str,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None,
) -> Run:
    """Validate, set threads, seed, pick the precision and take the provenance of a run; write
    ``config.json``. Every trainer (``train`` and the baselines without PPO) starts here."""
    config.validate()
    torch.set_num_threads(config.torch_threads or os.cpu_count() or 1)
    torch.manual_seed(config.seed)
    # No weight cache: parameters change inside the autocast region (optimiser steps), and a
    # cached bfloat16 copy would silently keep the old weights.
    autocast = (
        torch.autocast("cpu", dtype=torch.bfloat16, cache_enabled=False)
        if config.precision == "bf16" else contextlib.nullcontext()
    )
    out = Path(out_dir) if out_dir is not None else None
    started = provenance(command)  # commit and date as the run starts
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(out / "config.json", json.dumps(config.to_dict(), indent=2) + "\n")
    return Run(
        config, out, autocast, torch.Generator().manual_seed(config.seed), started, time.perf_counter(),
        on_evaluation, [],
    )


def load_training_demos(config: TrainConfig) -> Demonstrations:
    """The run's demonstrations (``config.demos_path()``), checked to be at ``config.coverage``
    (NAVIGATION, MAZE2D) or at noise 1 (FETCH)."""
    demos = load_demos(config.demos_path(), task=config.task)
    knob = config.knob
    expected = config.coverage if knob == "coverage" else 1.0
    if demos.metadata["params"].get(knob) != expected:
        raise ValueError(
            f"{config.demos_path()} holds demonstrations at {knob} "
            f"{demos.metadata['params'].get(knob)}, expected {expected}"
        )
    return demos


def train(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.training.train(...)",
) -> TrainResult:
    """Algorithm 1. ``on_evaluation(row)`` is called with each evaluation's metrics; a true
    return value stops training early. With ``out_dir``, writes there (each file atomically)

    - ``config.json`` at the start, ``metrics.csv`` after every evaluation;
    - ``checkpoint.pt`` (state dicts: load with ``torch.load(..., weights_only=True)``) and
      ``final.json`` (final goal completion, steps, wall-clock and provenance: ``command``,
      seed, commit, date, machine, versions) at the end.

    BC, BCO and SQIL do not use PPO: they go to their own trainers, which write the same files.
    """
    config.validate()
    if config.method not in PPO_METHODS:  # BC, BCO, SQIL
        from goalprox_tutorial.baselines import train_without_ppo  # baselines import this module

        return train_without_ppo(config, out_dir, progress, on_evaluation, command)
    run = start_run(config, out_dir, command, on_evaluation)

    # env -> networks -> reward source -> optimisers
    spec = get_task(config.task)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)
    demos = load_training_demos(config)
    model = ActorCritic(
        spec.state_shape, env.single_action_space, config.encoder, config.shared_encoder, config.normalize_obs,
        config.policy_heads,
    )
    reward_source = make_reward_source(config, demos, run.generator)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.ppo.learning_rate, eps=1e-5, fused=True)
    normalizer = ReturnNormalizer(config.num_envs, config.ppo.gamma) if config.normalize_rewards else None

    steps_per_update = config.num_envs * config.num_steps
    num_updates = config.total_steps // steps_per_update
    recent_episodes: collections.deque[bool] = collections.deque(maxlen=TRAIN_WINDOW)  # successes
    with run.autocast:
        pretrain_logs = reward_source.pretrain()
    run.evaluate(model, 0, pretrain_logs)
    bar = tqdm(total=num_updates * steps_per_update, desc=f"{config.method} {config.task}", unit="step",
               unit_scale=True, disable=not progress)
    logs: dict[str, float] = {}
    for update in range(1, num_updates + 1):
        if config.ppo.anneal_lr:
            progress_fraction = (update - 1) * steps_per_update / (config.lr_schedule_steps or config.total_steps)
            optimizer.param_groups[0]["lr"] = config.ppo.learning_rate * max(1.0 - progress_fraction, 0.0)
        with run.autocast:
            # roll out -> reward -> PPO update -> reward-source update
            rollout, obs = collect_rollout(env, model, obs, config.num_steps, with_values=True)
            if config.proximity_update_first:  # the authors' order: update, then reward
                source_logs = reward_source.update(rollout)
            raw_rewards, reward_logs = reward_source.rewards(rollout)
            rewards = normalizer(raw_rewards, rollout.dones) if normalizer is not None else raw_rewards
            values, next_values = rollout.values, rollout.next_values(model.value)
            # without bootstrapping at time-outs (authors' code) a truncation ends the return as a goal does
            no_bootstrap = rollout.terminated if config.ppo.bootstrap_truncation else rollout.dones
            advantages, returns = compute_gae(
                rewards, values, next_values, no_bootstrap, rollout.dones, config.ppo.gamma, config.ppo.gae_lambda,
            )
            batch = {
                "states": rollout.states.flatten(0, 1), "actions": rollout.actions.flatten(0, 1),
                "log_probs": rollout.log_probs.flatten(0, 1), "advantages": advantages.flatten(),
                "returns": returns.flatten(), "values": values.flatten(),
            }
            ppo_logs = ppo_update(model, optimizer, batch, config.ppo, run.generator)
            if config.normalize_obs:  # after the update: its log-probabilities and values used the old statistics
                model.obs_rms.update(rollout.states.flatten(0, 1).float())
            if not config.proximity_update_first:
                source_logs = reward_source.update(rollout)
        episodes = int(rollout.dones.sum())
        recent_episodes.extend(rollout.terminated[rollout.dones].tolist())  # time-major: in the order they ended
        logs = {
            **({"train_goal_completion": float(np.mean(recent_episodes))} if recent_episodes else {}),
            "train/success_rate": float(rollout.terminated.sum()) / max(episodes, 1),
            "train/episodes": episodes,
            "reward/raw_mean": raw_rewards.mean().item(),
            **reward_logs, **ppo_logs, **source_logs,
        }
        bar.update(steps_per_update)
        if update % config.eval_interval == 0 or update == num_updates:
            stop = run.evaluate(model, update * steps_per_update, logs)
            bar.set_postfix(goal_completion=f"{run.metrics[-1]['goal_completion']:.2f}")
            if stop:
                break
    bar.close()

    return run.finish(model, {"reward_source": reward_source.state_dict()}, reward_source)


def steps_to_reach(metrics: list[dict[str, float]], target: float) -> int | None:
    """Environment steps of the first evaluation with goal completion >= ``target`` (or None)."""
    return next((int(row["env_steps"]) for row in metrics if row["goal_completion"] >= target), None)


def final_summary(result: TrainResult, started: dict[str, Any]) -> dict[str, Any]:
    """What ``final.json`` holds: the last evaluation, time to 95%, and the provenance of the run
    (``started``, from ``artifacts.provenance`` at its start)."""
    last = result.metrics[-1]
    return {
        "task": result.config.task,
        "method": result.config.method,
        "variant": result.config.variant,
        result.config.knob: result.config.coverage if result.config.knob == "coverage" else result.config.noise,
        "seed": result.config.seed,
        "goal_completion": last["goal_completion"],
        "goal_completion_deterministic": last["goal_completion_deterministic"],
        "train_goal_completion": last.get("train_goal_completion"),  # last 100 training episodes (PPO methods)
        "env_steps": int(last["env_steps"]),
        "wall_time_s": last["wall_time_s"],
        "steps_to_95": steps_to_reach(result.metrics, 0.95),
        "eval_episodes": result.config.eval_episodes,
        **started,
        "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
