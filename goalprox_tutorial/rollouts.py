"""What Algorithm 1 moves around: a rollout of the batched environments, the agent-state
buffers of a learned reward, and the interface every reward source implements.

- ``Rollout`` / ``collect_rollout``: ``num_steps`` transitions of every copy, with the true
  s_{t+1} at episode ends (``Rollout.next_states``) and, for PPO, the values of the acting pass;
- ``evaluate_states``: a function of s_t and of the true s_{t+1}, in one chunked no-grad sweep;
- ``RewardSource``: offline pretraining, rewards for a rollout, an online update;
- ``RingBuffer`` (the one FIFO replay), ``StateBuffer`` (agent states) and ``FinishedEpisodes`` (the
  authors' whole episodes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from goalprox_tutorial.devices import device_of
from goalprox_tutorial.networks import in_chunks
from goalprox_tutorial.ppo import ActorCritic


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
    success: torch.Tensor  # (T, N) bool: the task's success of step t (info["success"], else terminated)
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

    def ppo_batch(
        self, advantages: torch.Tensor, returns: torch.Tensor, values: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """The flat batch ``ppo.ppo_update`` trains on: the rollout's states, actions and log-probabilities
        with ``advantages``, ``returns`` (``ppo.compute_gae``) and the ``values`` V(s_t) they were computed
        from, all (T, N), flattened."""
        return {
            "states": self.states.flatten(0, 1),
            "actions": self.actions.flatten(0, 1),
            "log_probs": self.log_probs.flatten(0, 1),
            "advantages": advantages.flatten(),
            "returns": returns.flatten(),
            "values": values.flatten(),
        }

    def all_states(self) -> torch.Tensor:
        """Every state the rollout touched, (T*N + N + D, *state): what ``evaluate_states`` scores."""
        return torch.cat([self.states.flatten(0, 1), self.last_states, self.final_states])


@torch.no_grad()
def collect_rollout(
    env: Any, model: ActorCritic, obs: np.ndarray, num_steps: int, with_values: bool = False
) -> tuple[Rollout, np.ndarray]:
    """Play ``num_steps`` steps of the stochastic policy in every copy of ``env`` from ``obs``.
    ``with_values`` also keeps V(s_t) from the same forward pass (``model.act_with_value``).

    ``env`` is a batched task env or any Gymnasium vector env with same-step autoreset (the true
    final observation of an episode in ``info["final_obs"]``). ``Rollout.after_goal`` comes from
    the env's ``reached_goal`` where it has one (the task envs), else it is all False.

    The policy acts where its weights are (``devices.device_of``): each step moves the batch of
    observations there once and the actions back once; what the env reports (ends, successes, final
    observations) is stacked on the host and moved once per rollout. The rollout's tensors are all on
    the policy's device.

    Returns the rollout and the observation to continue from.
    """
    mode = getattr(env, "metadata", {}).get("autoreset_mode")
    if mode is not None and mode != AutoresetMode.SAME_STEP:
        raise ValueError(
            f"collect_rollout needs a vector env with autoreset_mode=AutoresetMode.SAME_STEP (the true final "
            f"observation of every episode), got {mode}; e.g. gymnasium.vector.SyncVectorEnv(fns, "
            f"autoreset_mode=AutoresetMode.SAME_STEP)"
        )
    device = device_of(model)
    no_goal = np.zeros(len(obs), dtype=bool)
    states, actions, log_probs, terminated, truncated, after_goal, success = [], [], [], [], [], [], []
    finals, final_index, values = [], [], []
    for t in range(num_steps):
        obs_tensor = torch.as_tensor(obs).to(device)  # one copy of every env's observation
        after_goal.append(torch.as_tensor(getattr(env, "reached_goal", no_goal).copy()))
        if with_values:
            action, log_prob, value = model.act_with_value(obs_tensor)
            values.append(value)
        else:
            action, log_prob = model.act(obs_tensor)
        obs, _, term, trunc, info = env.step(action.cpu().numpy())  # one copy back
        states.append(obs_tensor)
        actions.append(action)
        log_probs.append(log_prob)
        terminated.append(torch.as_tensor(term))
        truncated.append(torch.as_tensor(trunc))
        success.append(torch.as_tensor(np.asarray(info.get("success", term), dtype=bool)))
        if "_final_obs" in info:
            ended = np.flatnonzero(info["_final_obs"])
            # np.stack: a Gymnasium SyncVectorEnv gives an object array (None where no episode ended)
            finals.append(torch.as_tensor(np.stack(info["final_obs"][ended])))
            final_index.append(torch.as_tensor(np.stack([np.full(len(ended), t), ended], axis=1)))
    state_shape = obs.shape[1:]
    rollout = Rollout(
        states=torch.stack(states),
        actions=torch.stack(actions),
        log_probs=torch.stack(log_probs),
        terminated=torch.stack(terminated).to(device),
        truncated=torch.stack(truncated).to(device),
        final_states=(
            torch.cat(finals) if finals else torch.zeros((0, *state_shape), dtype=torch.as_tensor(obs).dtype)
        ).to(device),
        final_index=(torch.cat(final_index) if final_index else torch.zeros((0, 2), dtype=torch.long)).to(device),
        last_states=torch.as_tensor(obs).to(device),
        after_goal=torch.stack(after_goal).to(device),
        success=torch.stack(success).to(device),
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
    scores = in_chunks(fn, states, chunk, dim=-1).float()
    steps, envs = rollout.actions.shape[:2]
    now = scores[..., : steps * envs].reshape(*scores.shape[:-1], steps, envs)
    following = torch.empty_like(now)
    following[..., :-1, :] = now[..., 1:, :]
    following[..., -1, :] = scores[..., steps * envs : steps * envs + envs]
    t, n = rollout.final_index[:, 0], rollout.final_index[:, 1]
    following[..., t, n] = scores[..., steps * envs + envs :]
    return now, following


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

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved (a trained run's reward source: ``training.load_trained``)."""
        if state:
            raise ValueError(f"{type(self).__name__} has no state to load, got {sorted(state)}")


class RingBuffer:
    """FIFO of the last ``capacity`` rows of named tensors, sampled uniformly: the replay of every
    learner in the package (agent states of Eq. 2 and of the discriminators' data, SQIL's
    transitions). Its rows live on the device of the first ``add``'s tensors; the random draws of
    ``sample`` are the CPU generator's on any device."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.data: dict[str, torch.Tensor] = {}  # name -> (capacity, ...), allocated at the first ``add``
        self.size = 0
        self._next = 0

    def add(self, **batch: torch.Tensor) -> None:
        """Append rows (B, ...) of every named tensor (the same names each time), overwriting the
        oldest once full."""
        batch = {name: value[-self.capacity :] for name, value in batch.items()}
        count = len(next(iter(batch.values())))
        if not count:
            return
        if not self.data:
            self.data = {
                name: torch.zeros((self.capacity, *v.shape[1:]), dtype=v.dtype, device=v.device)
                for name, v in batch.items()
            }
        slots = (self._next + torch.arange(count)) % self.capacity  # on the CPU: indices of any device's rows
        for name, value in batch.items():
            self.data[name][slots] = value
        self._next = int(slots[-1] + 1) % self.capacity
        self.size = min(self.size + count, self.capacity)

    def sample(self, count: int, generator: torch.Generator, replace: bool = True) -> dict[str, torch.Tensor]:
        """``count`` stored rows of every tensor (count, ...), drawn with or without replacement."""
        if self.size == 0:
            raise RuntimeError("the buffer is empty")
        if replace:
            index = torch.randint(self.size, (count,), generator=generator)
        elif count > self.size:
            raise ValueError(f"cannot draw {count} rows without replacement from {self.size}")
        else:
            index = torch.randperm(self.size, generator=generator)[:count]
        return {name: value[index] for name, value in self.data.items()}


class StateBuffer(RingBuffer):
    """``RingBuffer`` of the last ``capacity`` agent states (Table 3: 4,096)."""

    @property
    def states(self) -> torch.Tensor | None:
        """The stored states (capacity, *state), None before the first ``add``."""
        return self.data.get("states")

    def add(self, states: torch.Tensor) -> None:
        """Append states (B, *state)."""
        super().add(states=states)

    def sample(self, count: int, generator: torch.Generator, replace: bool = True) -> torch.Tensor:
        """``count`` stored states (count, *state)."""
        return super().sample(count, generator, replace)["states"]


class FinishedEpisodes:
    """The authors' agent data for Eq. 2: each environment's states are held until its episode
    ends, then the whole episode -- s_0 ... s_T, the final state included -- is released."""

    def __init__(self) -> None:
        self.pending: dict[int, list[torch.Tensor]] = {}  # env -> state chunks of its running episode
        self.pending_success: dict[int, bool] = {}  # env -> whether its running episode has succeeded

    def finished(self, rollout: Rollout, kept: torch.Tensor) -> list[tuple[torch.Tensor, bool, bool]]:
        """The episodes that ended in ``rollout``, each as (states (L, *state), success, with_final):
        its states in ``kept`` (T, N), then its final state s_T if the last step is kept
        (``with_final``); ``success``: the task's success at any step of the episode."""
        finals = {(int(t), int(n)): k for k, (t, n) in enumerate(rollout.final_index.tolist())}
        steps, envs = rollout.dones.shape
        released = []
        for n in range(envs):  # a loop over envs and episode ends per rollout, not per step
            start = 0
            for t in torch.nonzero(rollout.dones[:, n]).flatten().tolist():
                chunk = rollout.states[start : t + 1, n][kept[start : t + 1, n]]
                final = rollout.final_states[finals[(t, n)]][None] if kept[t, n] else chunk[:0]
                success = self.pending_success.pop(n, False) or bool(rollout.success[start : t + 1, n].any())
                released.append((torch.cat([*self.pending.pop(n, []), chunk, final]), success, bool(kept[t, n])))
                start = t + 1
            if start < steps:
                self.pending.setdefault(n, []).append(rollout.states[start:, n][kept[start:, n]])
                self.pending_success[n] = self.pending_success.get(n, False) or bool(rollout.success[start:, n].any())
        return released

    def add(self, rollout: Rollout, kept: torch.Tensor) -> torch.Tensor:
        """The states (K, *state) of the episodes that ended in ``rollout``, episode by episode;
        states outside ``kept`` (T, N) are left out (and a final state whose last step is)."""
        released = [states for states, _, _ in self.finished(rollout, kept)]
        if not released:
            return rollout.states[:0, 0]
        return torch.cat(released)
