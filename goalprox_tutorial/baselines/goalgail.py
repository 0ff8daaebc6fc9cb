"""GoalGAIL (Ding et al. 2019, "Goal-conditioned Imitation Learning") as the paper ran it: DDPG with
hindsight relabelling (HER) on the sparse task reward, plus a discriminator reward.

``python -m goalprox_tutorial train --task maze2d --method goalgail`` runs it (MAZE2D, FETCH; the
paper has no GoalGAIL on NAVIGATION). Unlike every other method here it is given the task's
success signal: the critic learns from r = reached(s') + w log D(s, s'), where reached is the
task's own success test on the (possibly relabelled) goal. Settings are the authors' code's
(``goal_prox/method/goal_gail_*.py`` and rl-toolkit's DDPG, as its README runs them), with its
bugs fixed:

- DDPG: deterministic actor MLP 256-256 (tanh, tanh output), critic Q(s, a) MLP 256-256 (tanh),
  hidden layers orthogonal (gain sqrt 2); Adam (eps 1e-5) at 1e-4 (actor) and 1e-3 (critic),
  gradient norms clipped to 0.5, soft target updates tau = 1e-3 after every step, gamma 0.99,
  batch 64, a replay of 1M transitions (``goalgail.*``).
- Exploration: uniform random actions for the first 10k environment steps; then, per step, a
  uniform random action with probability 0.3, else mu(s) + N(0, 0.2^2), clipped to [-1, 1].
- Updates: one critic and actor step per 2 environment steps, one discriminator step per 10
  (the paper's appendix F.3). The authors' code ran its policy updates twice (the DDPG loop of
  its parent class as well), 1 per environment step once 1,000 trajectories were stored; not here.
- HER: a sampled transition's goal is replaced, with probability 0.8, by the goal achieved at a
  future step of its episode (uniform over the steps from it to the episode's end); s and s' get
  the same goal. The authors' FETCH relabelling replaced the goal with itself (their state held
  the absolute goal); here FETCH's goal - object entries are relabelled for real.
- Discriminator D(s, s') (the goal enters through the states): MLP 64-64 (tanh), Adam 1e-4,
  binary cross-entropy, expert 1 / agent 0, each side's mean summed; per step 128 expert
  transitions, always relabelled with a future goal of their demonstration, and 128 agent
  transitions from the last 6 finished agent episodes, relabelled as the replay's.
- Reward: reached(s') + 0.1 log(sigmoid(D(s, s')) + 1e-20), computed with the current D on every
  sampled transition; no annealing, clipping or normalisation (as the authors').
- Bootstrapping: a step that reached the task's own goal and ended the episode does not bootstrap;
  time limits do (from the true final s'), as PPO does here (the authors' code did not).
- The batched env of the other methods (``num_envs`` copies) replaces the authors' one worker: the
  update ratios above are per environment step, so the number of copies changes only the order
  of the steps. Evaluation is the other methods' (both measures are the deterministic actor's).

The same learner without demonstrations or discriminator is ``train_ddpg_her`` (``--method
ddpg-her``, settings ``config.her``: OpenAI baselines' HER, with a state normaliser, three ReLU
layers, an action penalty and the critic's targets clipped to Q's range): DDPG + HER on the task's
success alone, the reward reached(s') and no bootstrapping once the (possibly relabelled) goal is
reached. It trains experts (the authors' HAND ROTATE expert was DDPG + HER); on HAND the hindsight
goal is the block's orientation.

The two trainers are here; their parts (the goals, the episode replay, the actor, critic and
explorer) are in ``her.py``.
"""

from __future__ import annotations

import copy
import os
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from goalprox_tutorial.baselines.common import StepLogs, evaluate_if_due, expert_transitions, finish_steps, start_steps
from goalprox_tutorial.baselines.her import (
    GOAL_TASKS,
    Critic,
    EpisodeReplay,
    Explorer,
    critic_targets,
    ddpg_actor,
    mlp,
    reached,
    relabel,
    success_targets,
)
from goalprox_tutorial.config import DDPGConfig, GoalGAILConfig, TrainConfig
from goalprox_tutorial.rollouts import collect_rollout
from goalprox_tutorial.runs import TrainResult, load_training_demos, start_run
from goalprox_tutorial.tasks import get_task, make_env


def train_goalgail(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.goalgail.train_goalgail(...)",
) -> TrainResult:
    """GoalGAIL for ``config.total_steps`` environment steps; writes the files of ``training.train``."""
    if config.task not in ("maze2d", "fetch_push", "fetch_pick"):
        raise ValueError(
            f"goalgail needs a goal-conditioned task (maze2d, fetch_push, fetch_pick), not {config.task!r}"
        )
    return _train_ddpg_her(config, config.goalgail, out_dir, progress, on_evaluation, command)


def train_ddpg_her(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.baselines.goalgail.train_ddpg_her(...)",
) -> TrainResult:
    """DDPG + HER on the task's success alone (``config.her``; no demonstrations, no discriminator):
    the reward is reached(s') on the (possibly relabelled) goal, and reaching it ends the goal's
    episode (no bootstrapping from there). How the authors trained their HAND ROTATE expert."""
    if config.task not in GOAL_TASKS:
        raise ValueError(f"ddpg-her needs a goal-conditioned task ({', '.join(GOAL_TASKS)}), not {config.task!r}")
    return _train_ddpg_her(config, config.her, out_dir, progress, on_evaluation, command)


def _train_ddpg_her(
    config: TrainConfig,
    g: DDPGConfig,
    out_dir: str | os.PathLike | None,
    progress: bool,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None,
    command: str,
) -> TrainResult:
    """The DDPG + HER loop with settings ``g``; with a discriminator reward (GoalGAIL) if ``g`` is a
    ``GoalGAILConfig``."""
    imitation = isinstance(g, GoalGAILConfig)
    if config.state_layout != "paper":  # relabel and reached read the paper's FETCH state
        raise ValueError(f"{config.method} reads FETCH's paper state layout, not {config.state_layout!r}")
    run = start_run(config, out_dir, command, on_evaluation)
    device = run.device
    spec = get_task(config.task)
    state_dim, action_dim = spec.state_shape[0], int(np.prod(spec.action_space.shape))
    if imitation:
        expert = expert_transitions(load_training_demos(config).without_actions())  # D reads (s, s') only
        expert_end = torch.as_tensor(np.cumsum(np.bincount(expert.trajectory.numpy())) - 1)[expert.trajectory]
        expert_states, expert_next_states = expert.states.to(device), expert.next_states.to(device)
    env = make_env(config.task, num_envs=config.num_envs, **config.env_params())
    obs, _ = env.reset(seed=config.seed * 10_000)

    actor, critic = ddpg_actor(config).to(device), Critic(state_dim, action_dim, g).to(device)
    critic.normalizer = actor.normalizer  # one set of state statistics
    target_actor, target_critic = (
        copy.deepcopy(actor).requires_grad_(False),
        copy.deepcopy(critic).requires_grad_(False),
    )
    target_actor.normalizer = target_critic.normalizer = actor.normalizer
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=g.actor_lr, eps=1e-5, fused=True)
    critic_optimizer = torch.optim.Adam(critic.parameters(), lr=g.critic_lr, eps=1e-5, fused=True)
    target_parameters = [*target_actor.parameters(), *target_critic.parameters()]
    source_parameters = [*actor.parameters(), *critic.parameters()]
    if imitation:
        discriminator = mlp(2 * state_dim, 1, 64, 2, "tanh", orthogonal=False).to(device)
        disc_optimizer = torch.optim.Adam(discriminator.parameters(), lr=g.discriminator_lr, fused=True)
    explorer = Explorer(actor, g.random_steps, g.random_probability, g.action_noise)
    replay = EpisodeReplay(g.buffer_size, state_dim, action_dim, device)
    staged = EpisodeReplay(config.num_envs * config.max_steps, state_dim, action_dim, device)  # episodes in progress
    lengths = torch.zeros(config.num_envs, dtype=torch.long, device=device)  # steps staged per copy
    copies = torch.arange(config.num_envs, device=device)

    def rewards_and_continuing(batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        if not imitation:
            return success_targets(config.task, batch)
        with torch.no_grad():
            logits = discriminator(torch.cat([batch["states"], batch["next_states"]], 1))[:, 0]
        success = reached(config.task, batch["next_states"])
        return success + g.reward_weight * torch.log(torch.sigmoid(logits) + 1e-20), (~batch["terminated"]).float()

    def policy_step() -> dict[str, float]:
        batch = replay.sample(
            torch.randint(replay.count - len(replay), replay.count, (g.batch_size,), generator=run.generator),
            config.task,
            g.relabel_probability,
            run.generator,
        )
        if g.normalize_obs:
            actor.normalizer.update(batch["states"])
        rewards, continuing = rewards_and_continuing(batch)
        with torch.no_grad():
            next_q = target_critic(batch["next_states"], target_actor(batch["next_states"]))
            targets = critic_targets(rewards, continuing, next_q, g.gamma, g.clip_targets)
        q = critic(batch["states"], batch["actions"])
        critic_loss = F.mse_loss(q, targets)
        critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        nn.utils.clip_grad_norm_(critic.parameters(), 0.5)
        critic_optimizer.step()
        actions = actor(batch["states"])
        actor_loss = -critic(batch["states"], actions).mean()
        if g.action_penalty:
            actor_loss = actor_loss + g.action_penalty * (actions**2).mean()
        actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()  # the critic's gradients from here are cleared at its next step
        nn.utils.clip_grad_norm_(actor.parameters(), 0.5)
        actor_optimizer.step()
        with torch.no_grad():  # soft target updates, all parameters at once
            torch._foreach_lerp_(target_parameters, source_parameters, g.tau)
        return {"losses/critic": critic_loss.item(), "losses/actor": actor_loss.item(), "ddpg/q": q.mean().item()}

    def discriminator_step() -> dict[str, float]:
        e = torch.randint(len(expert.states), (g.discriminator_batch,), generator=run.generator)
        offsets = (torch.rand(len(e), generator=run.generator) * (expert_end[e] - e + 1)).long()
        futures = expert_next_states[e + offsets].float()  # drawn on the CPU, read on the device
        expert_in = torch.cat(
            [
                relabel(config.task, expert_states[e].float(), futures),
                relabel(config.task, expert_next_states[e].float(), futures),
            ],
            1,
        )
        recent = replay.recent(g.recent_episodes)
        a = recent[torch.randint(len(recent), (g.discriminator_batch,), generator=run.generator)]
        agent = replay.sample(a, config.task, g.relabel_probability, run.generator)
        agent_in = torch.cat([agent["states"], agent["next_states"]], 1)
        logits = discriminator(torch.cat([expert_in, agent_in]))[:, 0]
        loss = F.softplus(-logits[: len(e)]).mean() + F.softplus(logits[len(e) :]).mean()
        disc_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        disc_optimizer.step()
        return {
            "discriminator/loss": loss.item(),
            "discriminator/expert_accuracy": (logits[: len(e)] > 0).float().mean().item(),
            "discriminator/agent_accuracy": (logits[len(e) :] < 0).float().mean().item(),
        }

    updates = {"policy": (policy_step, g.policy_updates_per_step)}  # per environment step
    if imitation:
        updates["discriminator"] = (discriminator_step, g.discriminator_updates_per_step)
    batched_steps = config.total_steps // config.num_envs
    logs = StepLogs()
    credit = {name: 0.0 for name in updates}  # updates owed, at the rates per environment step

    def parts() -> dict[str, Any]:  # what resuming needs (resume.py), in a fixed order
        networks = {"actor": actor, "critic": critic, "target_actor": target_actor, "target_critic": target_critic}
        optimizers = {"actor_optimizer": actor_optimizer, "critic_optimizer": critic_optimizer}
        learning = {"discriminator": discriminator, "disc_optimizer": disc_optimizer} if imitation else {}
        buffers = {"replay": replay, "staged": staged, "lengths": lengths, "credit": credit, "logs": logs}
        return {
            "env": env,
            "obs": obs,
            **networks,
            **optimizers,
            **learning,
            "explorer": explorer,
            **buffers,
            "generator": run.generator,
        }

    resumed, done, bar = start_steps(run, parts, actor, config, progress)
    obs, lengths, credit = resumed["obs"], resumed["lengths"], resumed["credit"]
    for step in range(done + 1, batched_steps + 1):
        with run.autocast:
            rollout, obs = collect_rollout(env, explorer, obs, 1)  # one step of every environment
            slots = copies * config.max_steps + lengths  # copy n's steps live in [n * max_steps, (n + 1) * max_steps)
            staged.states[slots], staged.next_states[slots] = (
                rollout.states[0].float(),
                rollout.next_states()[0].float(),
            )
            staged.actions[slots], staged.terminated[slots] = rollout.actions[0].float(), rollout.terminated[0]
            lengths += 1
            for n in torch.nonzero(rollout.dones[0]).flatten().tolist():  # the episodes that ended: into the replay
                episode = slice(n * config.max_steps, n * config.max_steps + int(lengths[n]))
                replay.add_episode(
                    staged.states[episode],
                    staged.actions[episode],
                    staged.next_states[episode],
                    staged.terminated[episode],
                )
            lengths[rollout.dones[0]] = 0
            logs.count(rollout)
            if len(replay):
                for name, (update, rate) in updates.items():
                    credit[name] += config.num_envs * rate
                    while credit[name] >= 1:
                        credit[name] -= 1
                        logs.add(update())
        bar.update(config.num_envs)
        if evaluate_if_due(run, actor, config, step, logs, parts):
            break
    extras = {"critic": critic.state_dict(), **({"discriminator": discriminator.state_dict()} if imitation else {})}
    return finish_steps(run, bar, actor, extras)
