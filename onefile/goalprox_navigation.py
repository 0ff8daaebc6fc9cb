"""Goal-proximity imitation learning from observation on NAVIGATION, the whole method in one file.

Lee, Szot, Sun, Lim, NeurIPS 2021. Top to bottom: settings, networks, goal proximity (labels, Eq. 1,
Eq. 5, Eq. 2), PPO (rollouts, GAE, the clipped update, return normalisation), Algorithm 1.

    python onefile/goalprox_navigation.py --total-steps 40960 --out runs/onefile_short   # 10 updates
    python onefile/goalprox_navigation.py --out runs/onefile_nav25                        # 2M steps

The environment, the demonstrations and the evaluation come from the package, the rest is here. The
settings are the package's NAVIGATION defaults (``TrainConfig()``) and the random numbers are drawn in
``goalprox_tutorial.training.train``'s order, so a run gives the package's numbers exactly
(``tests/test_onefile.py``). The package's options (ablations, other tasks) are left out.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import Tensor, nn
from torch.distributions import Categorical

from goalprox_tutorial import Demonstrations, load_demos, make_env
from goalprox_tutorial.evaluation import goal_completion

# ============================================================================ settings


@dataclass
class Settings:
    """Every setting, each a flag (``--total-steps``); defaults: NAVIGATION 25% coverage, Tables 2-3."""

    seed: int = 0  # of the networks, the sampling and the training environments
    coverage: float = 0.25  # of the demonstrations; training and evaluation use every start and goal
    demos: str = ""  # demonstration directory; "" = data/demos/navigation_cov<coverage>
    total_steps: int = 2_000_000  # environment steps: whole rollouts, floor(total / rollout) of them
    lr_schedule_steps: int = 5_000_000  # PPO's learning rate decays linearly to 0 over the paper's 5M steps
    max_steps: int = 50  # training episode length (evaluation: 50, Table 1)
    num_envs: int = 32  # environments stepped together
    num_steps: int = 128  # steps of each per rollout: 4,096 transitions per update (Table 2)
    eval_interval: int = 10  # updates between evaluations
    eval_episodes: int = 200  # fixed evaluation episodes, the same every time
    torch_threads: int = 1  # as the package: the same numbers on every machine; 0 = torch's default
    out: str = ""  # directory for metrics.csv ("" = none)
    # PPO (Table 2)
    learning_rate: float = 1e-3
    anneal_lr: bool = True
    epochs: int = 4
    minibatches: int = 4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.2  # of the ratio and of the value
    value_coef: float = 0.5
    entropy_coef: float = 0.01
    max_grad_norm: float = 0.5
    # goal proximity (Table 3)
    ensemble_size: int = 5
    proximity_lr: float = 1e-3
    proximity_batch: int = 32  # expert states per minibatch (and as many agent states in Eq. 2)
    pretrain_epochs: int = 5  # of Eq. 1
    online_samples: int = 32  # expert and agent states per Eq. 2 update (the authors' code: 128)
    agent_buffer_size: int = 4096  # FIFO of agent states
    delta: float = 0.8  # labels delta^(T - t) (the package's NAVIGATION default; Table 3: 0.95)
    uncertainty_coef: float = 0.01  # lambda of Eq. 5


def parse_settings(argv: list[str] | None = None) -> Settings:
    """``Settings`` from the command line: one flag per field, ``--no-anneal-lr`` for a bool."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Settings):
        kind = {"action": argparse.BooleanOptionalAction} if isinstance(f.default, bool) else {"type": type(f.default)}
        parser.add_argument("--" + f.name.replace("_", "-"), default=f.default, help=f"default {f.default}", **kind)
    return Settings(**vars(parser.parse_args(argv)))


# ============================================================================ networks (appendix F.2)


class ConvEncoder(nn.Module):
    """The authors' CNN, CONV(2,1,16)-MaxPool(2)-ReLU-CONV(2,1,32)-ReLU-CONV(2,1,64)-ReLU (19 -> 18 -> 9 -> 8 -> 7),
    for ``members`` networks at once: the first convolution maps the shared input to every member's channels,
    the later ones are grouped by member. States (B, 19, 19, 4) -> features (M, B, 7*7*64)."""

    def __init__(self, members: int = 1, channels: int = 4) -> None:
        super().__init__()
        m = self.members = members
        layers = [nn.Conv2d(channels, 16 * m, 2), nn.MaxPool2d(2), nn.ReLU()]  # pool first: on 4x fewer values
        layers += [nn.Conv2d(16 * m, 32 * m, 2, groups=m), nn.ReLU(), nn.Conv2d(32 * m, 64 * m, 2, groups=m), nn.ReLU()]
        self.convs = nn.Sequential(*layers).to(memory_format=torch.channels_last)  # 2-3x faster on CPU

    def forward(self, states: Tensor) -> Tensor:
        x = states.float().permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)  # a view: NCHW
        h = self.convs(x)  # (B, M * 64, 7, 7)
        batch, _, height, width = h.shape
        h = h.reshape(batch, self.members, -1, height, width).permute(1, 0, 3, 4, 2)  # (M, B, 7, 7, 64)
        return h.reshape(self.members, batch, -1)


class ActorCritic(nn.Module):
    """pi(a|s) and V(s): the CNN shared by two heads of two fully-connected layers of 64."""

    def __init__(self, num_actions: int = 4) -> None:
        super().__init__()
        self.encoder, f, n = ConvEncoder(), 7 * 7 * 64, num_actions
        self.actor = nn.Sequential(nn.Linear(f, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, n))
        self.critic = nn.Sequential(nn.Linear(f, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 1))

    def forward(self, states: Tensor) -> tuple[Categorical, Tensor]:
        """pi(.|s) and V(s) (B,) for states (B, 19, 19, 4)."""
        features = self.encoder(states)[0]
        return Categorical(logits=self.actor(features).float()), self.critic(features).float().squeeze(-1)

    def act(self, states: Tensor, deterministic: bool = False) -> tuple[Tensor, Tensor]:
        """Actions (B,) and their log-probabilities (B,): what ``goal_completion`` calls."""
        dist = Categorical(logits=self.actor(self.encoder(states)[0]).float())
        actions = dist.probs.argmax(-1) if deterministic else dist.sample()
        return actions, dist.log_prob(actions)


class EnsembleLinear(nn.Module):
    """One linear layer per member, (M, B, in) -> (M, B, out); each member initialised as ``nn.Linear``."""

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        layers = [nn.Linear(in_features, out_features) for _ in range(members)]
        self.weight = nn.Parameter(torch.stack([layer.weight.T for layer in layers]).detach())  # (M, in, out)
        self.bias = nn.Parameter(torch.stack([layer.bias[None] for layer in layers]).detach())  # (M, 1, out)

    def forward(self, x: Tensor) -> Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class ProximityEnsemble(nn.Module):
    """f_phi: ``members`` networks (the CNN, 64 ReLU, a linear output) in one pass, (B, 19, 19, 4) -> (M, B)."""

    def __init__(self, members: int = 5) -> None:
        super().__init__()
        self.encoder = ConvEncoder(members)
        self.hidden, self.out = EnsembleLinear(members, 7 * 7 * 64, 64), EnsembleLinear(members, 64, 1)

    def forward(self, states: Tensor) -> Tensor:
        return self.out(torch.relu(self.hidden(self.encoder(states)))).squeeze(-1)


# ============================================================================ goal proximity (Section 3)


def proximity_labels(lengths: list[int], delta: float) -> Tensor:
    """y_t = delta^(T - t) for the T + 1 states of each demonstration, concatenated (sum (T_i + 1),)."""
    return torch.as_tensor(np.concatenate([(delta ** (t - np.arange(t + 1))).astype(np.float32) for t in lengths]))


def squared_error(predictions: Tensor, labels: Tensor | float) -> Tensor:
    """Eq. 1 for predictions (M, B) and labels (B,): the mean over states, summed over members."""
    return ((predictions - labels) ** 2).mean(dim=1).sum()


@torch.no_grad()
def score_transitions(fn: Callable[[Tensor], Tensor], rollout: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
    """``fn`` (B, 19, 19, 4) -> (..., B) on s_t and on the true s_{t+1} of every transition, each state
    scored once, in chunks of 256: now, next (..., T, N)."""
    steps, envs = rollout["actions"].shape
    states = torch.cat([rollout["states"].flatten(0, 1), rollout["last_states"], rollout["final_states"]])
    scores = torch.cat([fn(states[i : i + 256]) for i in range(0, len(states), 256)], dim=-1).float()
    now = scores[..., : steps * envs].reshape(*scores.shape[:-1], steps, envs)
    following = torch.cat([now[..., 1:, :], scores[..., None, steps * envs : (steps + 1) * envs]], dim=-2)
    t, n = rollout["final_index"].T
    following[..., t, n] = scores[..., (steps + 1) * envs :]  # where an episode ended: its final state
    return now, following


class GoalProximity:
    """Algorithm 1's reward: f_phi pretrained by Eq. 1, rewarding by Eq. 5, updated online by Eq. 2 from
    a FIFO of the last ``agent_buffer_size`` agent states."""

    def __init__(self, demos: Demonstrations, s: Settings, generator: torch.Generator) -> None:
        self.s, self.generator = s, generator
        self.expert_states = torch.as_tensor(np.concatenate(demos.observations))  # (N_e, 19, 19, 4)
        self.expert_labels = proximity_labels([len(o) - 1 for o in demos.observations], s.delta)  # (N_e,)
        self.ensemble = ProximityEnsemble(s.ensemble_size)
        self.optimizer = torch.optim.Adam(self.ensemble.parameters(), lr=s.proximity_lr, fused=True)
        self.agent_states, self.agent_count, self.agent_next = torch.empty(0), 0, 0

    def step(self, loss: Tensor) -> float:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return loss.item()

    def pretrain(self) -> dict[str, float]:
        """Eq. 1 offline: ``pretrain_epochs`` passes over the expert states, min (f(s_t) - delta^(T - t))^2."""
        losses, size = [], self.s.proximity_batch
        for _ in range(self.s.pretrain_epochs):
            order = torch.randperm(len(self.expert_states), generator=self.generator)
            for idx in order.split(size):
                loss = squared_error(self.ensemble(self.expert_states[idx]), self.expert_labels[idx])  # Eq. 1
                losses.append(self.step(loss))
        per_epoch = -(-len(self.expert_states) // size)
        return {"proximity/pretrain_loss": float(np.mean(losses[-per_epoch:]))} if losses else {}

    def rewards(self, rollout: dict) -> tuple[Tensor, dict[str, float]]:
        """Eq. 5, R(s, s') = clip(fbar(s'), 0, 1) - clip(fbar(s), 0, 1) - lambda U(s'), fbar the members'
        mean and U their (population) std: rewards (T, N) and logs."""
        now, following = score_transitions(self.ensemble, rollout)  # (M, T, N) each
        mean_now, mean_next, std_next = now.mean(0), following.mean(0), following.std(0, unbiased=False)
        rewards = mean_next.clamp(0, 1) - mean_now.clamp(0, 1) - self.s.uncertainty_coef * std_next  # Eq. 5
        return rewards, {"proximity/mean": mean_now.mean().item(), "proximity/uncertainty": std_next.mean().item()}

    def add_agent_states(self, states: Tensor) -> None:
        """Into the FIFO, overwriting the oldest. NAVIGATION's episodes end at the goal, so every state the
        agent acted in is an agent state."""
        capacity, states = self.s.agent_buffer_size, states[-self.s.agent_buffer_size :]
        if not self.agent_count:
            self.agent_states = torch.zeros((capacity, *states.shape[1:]), dtype=states.dtype)
        slots = (self.agent_next + torch.arange(len(states))) % capacity
        self.agent_states[slots] = states
        self.agent_next, self.agent_count = int(slots[-1] + 1) % capacity, min(self.agent_count + len(states), capacity)

    def update(self, rollout: dict) -> dict[str, float]:
        """Eq. 2 online: Eq. 1 on ``online_samples`` expert states + mean f(s)^2 on as many agent states
        (pushed to 0), drawn with replacement, in minibatches of ``proximity_batch``."""
        self.add_agent_states(rollout["states"].flatten(0, 1))
        count, size = self.s.online_samples, self.s.proximity_batch
        index = torch.randint(len(self.expert_states), (count,), generator=self.generator)
        expert, labels = self.expert_states[index], self.expert_labels[index]
        agent = self.agent_states[torch.randint(self.agent_count, (count,), generator=self.generator)]
        logs: dict[str, list[float]] = {"loss": [], "expert_prediction": [], "agent_prediction": []}
        for start in range(0, count, size):
            part = slice(start, start + size)
            expert_pred, agent_pred = self.ensemble(expert[part]), self.ensemble(agent[part])  # (M, B) each
            loss = squared_error(expert_pred, labels[part]) + squared_error(agent_pred, 0.0)  # Eq. 2
            logs["loss"].append(self.step(loss))
            logs["expert_prediction"].append(expert_pred.mean().item())
            logs["agent_prediction"].append(agent_pred.mean().item())
        return {f"proximity/{name}": float(np.mean(values)) for name, values in logs.items()}


# ============================================================================ PPO (Schulman et al. 2017)


@torch.no_grad()
def collect_rollout(env: Any, model: ActorCritic, obs: np.ndarray, num_steps: int) -> tuple[dict, np.ndarray]:
    """``num_steps`` steps of the stochastic policy in every copy: states (T, N, 19, 19, 4), actions,
    log_probs, values, terminated, truncated, success (T, N); last_states (N, ...); the true final
    states (D, ...) of the episodes that ended, at final_index (D, 2) = (t, n)."""
    keys = ("states", "actions", "log_probs", "values", "terminated", "truncated", "success")
    data: dict[str, list] = {key: [] for key in (*keys, "final_states", "final_index")}
    for t in range(num_steps):
        states = torch.as_tensor(obs)
        dist, value = model(states)
        action = dist.sample()
        obs, _, terminated, truncated, info = env.step(action.numpy())  # a copy that ended is reset at once
        step = (states, action, dist.log_prob(action), value, terminated, truncated, info["success"])
        for key, x in zip(keys, step):
            data[key].append(torch.as_tensor(x))
        if "_final_obs" in info:
            ended = np.flatnonzero(info["_final_obs"])
            data["final_states"].append(torch.as_tensor(info["final_obs"][ended]))
            data["final_index"].append(torch.as_tensor(np.stack([np.full(len(ended), t), ended], axis=1)))
    rollout = {key: torch.stack(data[key]) for key in keys}
    rollout["last_states"] = torch.as_tensor(obs)
    no_final = (rollout["states"][:0, 0], torch.zeros((0, 2), dtype=torch.long))  # where no episode ended
    for key, empty in zip(("final_states", "final_index"), no_final):
        rollout[key] = torch.cat(data[key]) if data[key] else empty
    return rollout, obs


@torch.no_grad()
def next_values(model: ActorCritic, rollout: dict) -> Tensor:
    """V of the true s_{t+1} of every transition (T, N): the acting pass's values, then V of the last
    states and of the final states of the episodes that ended."""
    following = torch.cat([rollout["values"][1:], model(rollout["last_states"])[1][None]])
    if len(rollout["final_states"]):
        following[tuple(rollout["final_index"].T)] = model(rollout["final_states"])[1]
    return following


def compute_gae(
    rewards: Tensor, values: Tensor, next_values: Tensor, terminated: Tensor, dones: Tensor, gamma: float, lam: float
) -> tuple[Tensor, Tensor]:
    """Generalised advantage estimates and returns (T, N): bootstrap at a time limit, not at the goal."""
    advantages, running = torch.zeros_like(rewards), torch.zeros_like(rewards[0])
    not_terminated, not_done = 1.0 - terminated.float(), 1.0 - dones.float()
    for t in reversed(range(len(rewards))):
        delta = rewards[t] + gamma * not_terminated[t] * next_values[t] - values[t]
        running = delta + gamma * lam * not_done[t] * running
        advantages[t] = running
    return advantages, advantages + values


def ppo_update(
    model: ActorCritic, optimizer: torch.optim.Adam, batch: dict[str, Tensor], s: Settings, generator: torch.Generator
) -> dict[str, float]:
    """``s.epochs`` passes of minibatch PPO over the flat ``batch`` (states, actions, log_probs, advantages,
    returns, values: (B, ...)); a minibatch's gradient is summed over slices of ``microbatch`` samples
    (faster in the CPU cache). Returns the mean losses."""
    size, microbatch = len(batch["advantages"]), 256
    minibatch = size // s.minibatches
    totals = dict.fromkeys(("policy", "value", "entropy", "approx_kl", "clip_fraction"), 0.0)
    first_kl = None
    for _ in range(s.epochs):
        order = torch.randperm(size, generator=generator)
        for start in range(0, minibatch * s.minibatches, minibatch):
            idx = order[start : start + minibatch]
            adv = batch["advantages"][idx]
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)  # normalised per minibatch
            optimizer.zero_grad(set_to_none=True)
            for part in range(0, minibatch, microbatch):
                i, a = idx[part : part + microbatch], adv[part : part + microbatch]
                dist, values = model(batch["states"][i])
                entropy = dist.entropy()  # before log pi: the order autograd sums the actor's gradient in
                log_ratio = dist.log_prob(batch["actions"][i]) - batch["log_probs"][i]
                ratio = log_ratio.exp()
                policy_loss = -torch.min(ratio * a, ratio.clamp(1 - s.clip_coef, 1 + s.clip_coef) * a)
                returns, old = batch["returns"][i], batch["values"][i]
                clipped_values = old + (values - old).clamp(-s.clip_coef, s.clip_coef)
                value_loss = 0.5 * torch.max((values - returns) ** 2, (clipped_values - returns) ** 2)
                loss = policy_loss + s.value_coef * value_loss - s.entropy_coef * entropy
                (loss.sum() / minibatch).backward()
                kl, clipped = (ratio - 1) - log_ratio, ((ratio - 1).abs() > s.clip_coef).float()
                for name, x in zip(totals, (policy_loss, value_loss, entropy, kl, clipped)):
                    totals[name] += x.detach().sum().item()
            first_kl = totals["approx_kl"] / minibatch if first_kl is None else first_kl  # ~0: before any step
            nn.utils.clip_grad_norm_(model.parameters(), s.max_grad_norm)
            optimizer.step()
    samples, returns = s.epochs * minibatch * s.minibatches, batch["returns"].float()
    explained = 1.0 - (returns - batch["values"].float()).var() / returns.var()  # of the returns by V, before
    return {
        **{f"losses/{name}": value / samples for name, value in totals.items()},
        "losses/first_minibatch_kl": first_kl,
        "losses/explained_variance": explained.item() if returns.var() > 0 else float("nan"),
    }


class ReturnNormalizer:
    """Rewards divided by the running std of each environment's discounted return G <- gamma G + r (F.3)."""

    def __init__(self, num_envs: int, gamma: float) -> None:
        self.gamma, self.returns = gamma, torch.zeros(num_envs, dtype=torch.float64)
        self.mean, self.var, self.count = (torch.tensor(x, dtype=torch.float64) for x in (0.0, 1.0, 1e-4))

    def __call__(self, rewards: Tensor, dones: Tensor) -> Tensor:
        """rewards, dones (T, N) -> normalised rewards (T, N); no mean is subtracted (the sign is kept)."""
        for t in range(len(rewards)):
            self.returns = self.returns * self.gamma + rewards[t].double()
            mean, var, count = self.returns.mean(0), self.returns.var(0, unbiased=False), len(self.returns)
            delta, total = mean - self.mean, self.count + count  # Chan et al.'s parallel update
            self.mean = self.mean + delta * count / total
            self.var = (self.var * self.count + var * count + delta**2 * self.count * count / total) / total
            self.count = total
            self.returns[dones[t]] = 0.0
        return (rewards / torch.sqrt(self.var.float() + 1e-8)).float()


# ============================================================================ Algorithm 1


def evaluate(model: ActorCritic, s: Settings) -> dict[str, float]:
    """Goal completion on the ``eval_episodes`` fixed episodes (all starts and goals), stochastic and greedy."""
    params, n = {"max_steps": 50, "coverage": 1.0}, s.eval_episodes  # goal_completion keeps the global RNG
    stochastic, greedy = (goal_completion(model, "navigation", params, n, det, s.seed) for det in (False, True))
    return {"goal_completion": stochastic, "goal_completion_deterministic": greedy}


def train(s: Settings, log: Callable[[str], None] | None = print) -> list[dict[str, float]]:
    """Algorithm 1; returns a row of metrics per evaluation, as the package's ``metrics.csv``."""
    if s.torch_threads:
        torch.set_num_threads(s.torch_threads)
    torch.manual_seed(s.seed)  # the global generator: initialisation and the policy's actions
    generator = torch.Generator().manual_seed(s.seed)  # pretraining order, PPO's minibatches, Eq. 2's samples
    # env -> policy -> demonstrations -> proximity function -> PPO's optimiser: the package's order of draws
    env = make_env("navigation", num_envs=s.num_envs, max_steps=s.max_steps, coverage=1.0)
    obs, _ = env.reset(seed=s.seed * 10_000)
    model = ActorCritic()
    demos = load_demos(s.demos or Path(__file__).resolve().parents[1] / f"data/demos/navigation_cov{s.coverage}")
    proximity = GoalProximity(demos, s, generator)
    optimizer = torch.optim.Adam(model.parameters(), lr=s.learning_rate, eps=1e-5, fused=True)
    normalize, recent, rows, started = ReturnNormalizer(s.num_envs, s.gamma), [], [], time.perf_counter()

    def log_row(env_steps: int, logs: dict[str, float]) -> None:
        """Evaluate, then add a row of metrics (to ``out/metrics.csv``) and print it."""
        completion = evaluate(model, s)
        rows.append({"env_steps": env_steps, "wall_time_s": round(time.perf_counter() - started, 2), **completion})
        rows[-1].update(logs)
        if log:
            loss = logs.get("proximity/loss", logs.get("proximity/pretrain_loss", float("nan")))
            stochastic, greedy = completion.values()
            line = f"{env_steps:>9,} steps {rows[-1]['wall_time_s']:6.0f} s  goal completion {stochastic:.3f}"
            log(f"{line} (greedy {greedy:.3f})  proximity loss {loss:.4f}")
        if s.out:
            Path(s.out).mkdir(parents=True, exist_ok=True)
            with open(Path(s.out) / "metrics.csv", "w", newline="") as file:
                writer = csv.DictWriter(file, fieldnames=list(dict.fromkeys(key for row in rows for key in row)))
                writer.writeheader()
                writer.writerows(rows)

    log_row(0, proximity.pretrain())  # Eq. 1
    steps_per_update = s.num_envs * s.num_steps
    num_updates = s.total_steps // steps_per_update
    for update in range(1, num_updates + 1):
        if s.anneal_lr:  # linear decay over the paper's 5M steps
            fraction = (update - 1) * steps_per_update / (s.lr_schedule_steps or s.total_steps)
            optimizer.param_groups[0]["lr"] = s.learning_rate * max(1.0 - fraction, 0.0)
        rollout, obs = collect_rollout(env, model, obs, s.num_steps)  # roll out the policy
        raw_rewards, reward_logs = proximity.rewards(rollout)  # Eq. 5
        terminated, dones = rollout["terminated"], rollout["terminated"] | rollout["truncated"]
        rewards, values = normalize(raw_rewards, dones), rollout["values"]
        following = next_values(model, rollout)
        advantages, returns = compute_gae(rewards, values, following, terminated, dones, s.gamma, s.gae_lambda)
        batch = {key: rollout[key].flatten(0, 1) for key in ("states", "actions", "log_probs")}
        batch.update(advantages=advantages.flatten(), returns=returns.flatten(), values=values.flatten())
        ppo_logs = ppo_update(model, optimizer, batch, s, generator)  # PPO
        proximity_logs = proximity.update(rollout)  # Eq. 2
        ended = rollout["success"][dones]  # the training episodes that ended, in the order they did
        recent = (recent + ended.tolist())[-100:]  # the authors' goal completion: the last 100 episodes
        logs = {
            **({"train_goal_completion": float(np.mean(recent))} if recent else {}),
            "train/success_rate": float(ended.sum()) / max(len(ended), 1),
            "train/episodes": len(ended),
            "reward/raw_mean": raw_rewards.mean().item(),
            **reward_logs,
            **ppo_logs,
            **proximity_logs,
        }
        if update % s.eval_interval == 0 or update == num_updates:
            log_row(update * steps_per_update, logs)
    return rows


if __name__ == "__main__":
    train(parse_settings(), log=functools.partial(print, flush=True))
