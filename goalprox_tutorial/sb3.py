"""The goal-proximity reward inside Stable-Baselines3 (SB3): Algorithm 1 around SB3's PPO.

Three pieces, used as ``recipes/sb3_goalprox.py`` does:

- ``BatchedVecEnv``: an SB3 ``VecEnv`` over a Gymnasium vector env with same-step autoreset -- the
  package's batched tasks (``tasks.make_env``, ``gymnasium.make_vec("goalprox_tutorial/...")``),
  stepped as one array operation; an SB3 ``DummyVecEnv`` of ``gymnasium.make`` envs works as well;
- ``VecGoalProximityReward``: a ``VecEnvWrapper`` that replaces the env's reward with Eq. 5 of a
  ``proximity.GoalProximityReward``, computed by its own ``rewards()`` on each step's transitions
  (the true final observation, ``infos[i]["terminal_observation"]``, at episode ends), and keeps the
  transitions for Eq. 2; the task's own reward stays in ``infos[i]["task_reward"]``;
- ``GoalProximityCallback``: pretrains with Eq. 1 before learning and runs Eq. 2 on each rollout.

Wrap the raw env first (the reward reads raw states), then SB3's ``VecNormalize`` outside it for
the return normalisation of F.3 (and the observation normalisation of the MuJoCo tasks)::

    venv = VecNormalize(VecGoalProximityReward(BatchedVecEnv(env), source), norm_obs=False, gamma=0.99)
    PPO("MlpPolicy", venv, policy_kwargs=policy_kwargs(config), **ppo_kwargs(config)).learn(
        steps, callback=GoalProximityCallback())

The order within an iteration is SB3's: roll out (Eq. 5 per step), Eq. 2 at the rollout's end
(``on_rollout_end``), then the PPO update. The package's Algorithm 1 updates PPO first, then runs
Eq. 2; the rewards of a rollout are computed before either, and PPO's update does not read the
proximity function, so the two orders train the same functions (up to random numbers).

NAVIGATION's states are one-hot grids, ``uint8`` in {0, 1} (the dtype every committed result was
made with). SB3's ``check_env`` reads any 3-d ``uint8`` box as an image and warns that its bounds
are not [0, 255] and that it is smaller than 36x36 for SB3's ``CnnPolicy``; neither applies here:
``policy_kwargs`` gives SB3's policy the package's own CNN (``GridCNN``, appendix F.2) as its
features extractor, and ``normalize_images=False`` says there is nothing to rescale (SB3 would not
divide a box with bounds 0-1 by 255 anyway; the flag makes it explicit).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize
from torch import nn

from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.networks import GridEncoder
from goalprox_tutorial.proximity import GoalProximityReward
from goalprox_tutorial.rollouts import Rollout

# --- the batched tasks as an SB3 VecEnv -------------------------------------------------------------


class BatchedVecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a Gymnasium ``VectorEnv`` with ``AutoresetMode.SAME_STEP``
    (the package's batched tasks): one ``env.step`` for all copies, SB3's ``infos`` built from it.

    A copy whose episode ended gets ``infos[i]["terminal_observation"]`` (the env's
    ``info["final_obs"][i]``), ``"TimeLimit.truncated"`` (truncated and not terminated, as SB3's
    ``DummyVecEnv``) and ``"is_success"`` (the task's ``success`` at any step of the episode); every
    per-copy entry of the env's ``info`` (``success``, MAZE2D's ``at_goal``, ...) is copied into
    each copy's dict. ``seed(s)`` (SB3 calls it with the model's seed) resets copy ``i`` with
    ``s + i`` at the next ``reset()``, as the package's training seeds its copies.
    """

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        mode = env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"BatchedVecEnv needs a vector env with autoreset_mode=AutoresetMode.SAME_STEP (the true final "
                f"observation of every episode in info['final_obs']), got {mode}"
            )
        self.env = env
        self._actions: np.ndarray | None = None
        self._succeeded = np.zeros(env.num_envs, dtype=bool)
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self) -> np.ndarray:
        seeds = None if any(seed is None for seed in self._seeds) else [int(seed) for seed in self._seeds]
        obs, _ = self.env.reset(seed=seeds)
        self._reset_seeds()
        self._reset_options()
        self._succeeded[:] = False
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, terminated, truncated, info = self.env.step(self._actions)
        terminated, truncated = np.asarray(terminated, dtype=bool), np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        self._succeeded |= np.asarray(info.get("success", terminated), dtype=bool)
        per_copy = {
            key: value
            for key, value in info.items()
            if not key.startswith("_") and key != "final_obs" and np.shape(value)[:1] == (self.num_envs,)
        }
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            entry = {key: value[i].item() if np.ndim(value[i]) == 0 else value[i] for key, value in per_copy.items()}
            entry["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            if dones[i]:
                entry["terminal_observation"] = info["final_obs"][i]
                entry["is_success"] = bool(self._succeeded[i])
            infos.append(entry)
        self._succeeded[dones] = False
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def _count(self, indices: Any) -> int:
        return len(list(self._get_indices(indices)))

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The batched env's attribute, once per copy asked for (the copies share it)."""
        return [getattr(self.env, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        """Calls the batched env's method once; its result is given for each copy asked for."""
        return [getattr(self.env, method_name)(*method_args, **method_kwargs)] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        return [False] * self._count(indices)

    def get_images(self) -> list[None]:
        return [None] * self.num_envs


# --- Eq. 5 as the env's reward ----------------------------------------------------------------------


def _tensor(array: Any) -> torch.Tensor:
    return torch.as_tensor(np.array(array))  # a copy: an env may reuse its buffers


class VecGoalProximityReward(VecEnvWrapper):
    """Replaces the reward of ``venv`` (an SB3 ``VecEnv`` of raw task states) with Eq. 5 of
    ``reward_source``: ``reward_source.rewards`` on each step's transitions, s_t -> the true s_{t+1}
    (``infos[i]["terminal_observation"]`` where the episode ended), so the rewards are those the
    package's Algorithm 1 gives the same transitions. ``infos[i]["task_reward"]`` keeps the env's.

    The transitions since the last ``take_rollout()`` are kept (as a ``rollouts.Rollout``, with
    ``after_goal`` from the env's ``at_goal``, else ``terminated``, as the batched tasks' own
    ``reached_goal``) for Eq. 2, which ``GoalProximityCallback`` runs at the end of each rollout.
    The action-input ablation (``action_input``) needs a_{t+1}, which no env step knows: refused.
    """

    def __init__(self, venv: VecEnv, reward_source: GoalProximityReward) -> None:
        if not isinstance(reward_source, GoalProximityReward):
            kind = type(reward_source).__name__
            raise TypeError(f"reward_source must be a proximity.GoalProximityReward, got {kind}")
        if reward_source.config.action_input:
            raise ValueError("the action-input ablation f(s, a) rewards with a_{t+1}, which an env step does not know")
        super().__init__(venv)
        self.reward_source = reward_source
        self.pretrained = False  # GoalProximityCallback: Eq. 1 once, however many times learn() is called
        self._obs: np.ndarray | None = None
        self._actions: np.ndarray | None = None
        self._reached = np.zeros(self.num_envs, dtype=bool)
        self._steps: list[Rollout] = []
        self._logs: list[dict[str, float]] = []

    def reset(self) -> np.ndarray:
        """Reset ``venv``; transitions kept from before are dropped (they do not lead to the new states)."""
        self._obs = self.venv.reset()
        self._reached[:] = False
        self._steps, self._logs = [], []
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.array(actions)
        self.venv.step_async(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        obs, task_rewards, dones, infos = self.venv.step_wait()
        dones = np.asarray(dones, dtype=bool)
        truncated = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos]) & dones
        terminated = dones & ~truncated
        ended = np.flatnonzero(dones)
        finals = [infos[i]["terminal_observation"] for i in ended]
        success = np.array([bool(info.get("success", term)) for info, term in zip(infos, terminated)])
        step = Rollout(
            states=_tensor(self._obs)[None],
            actions=_tensor(self._actions)[None],
            log_probs=torch.zeros(1, self.num_envs),
            terminated=torch.as_tensor(terminated)[None],
            truncated=torch.as_tensor(truncated)[None],
            final_states=_tensor(np.stack(finals)) if finals else _tensor(obs[:0]),
            final_index=torch.as_tensor(np.stack([np.zeros_like(ended), ended], axis=1), dtype=torch.long),
            last_states=_tensor(obs),
            after_goal=torch.as_tensor(self._reached.copy())[None],
            success=torch.as_tensor(success)[None],
        )
        rewards, logs = self.reward_source.rewards(step)  # Eq. 5, (1, N)
        self._steps.append(step)
        self._logs.append(logs)
        at_goal = np.array([bool(info.get("at_goal", term)) for info, term in zip(infos, terminated)])
        self._reached |= at_goal
        self._reached[dones] = False
        for info, task_reward in zip(infos, task_rewards):
            info["task_reward"] = float(task_reward)
        self._obs = obs
        return obs, rewards[0].numpy().astype(np.float32), dones, infos

    def take_rollout(self) -> Rollout | None:
        """The transitions since the last call, as one ``Rollout`` (T, N) (None if there are none)."""
        steps, self._steps = self._steps, []
        if not steps:
            return None
        final_index = torch.cat([step.final_index + torch.tensor([t, 0]) for t, step in enumerate(steps)])
        return Rollout(
            states=torch.cat([step.states for step in steps]),
            actions=torch.cat([step.actions for step in steps]),
            log_probs=torch.cat([step.log_probs for step in steps]),
            terminated=torch.cat([step.terminated for step in steps]),
            truncated=torch.cat([step.truncated for step in steps]),
            final_states=torch.cat([step.final_states for step in steps]),
            final_index=final_index,
            last_states=steps[-1].last_states,
            after_goal=torch.cat([step.after_goal for step in steps]),
            success=torch.cat([step.success for step in steps]),
        )

    def take_logs(self) -> dict[str, float]:
        """The mean of each reward statistic (``proximity/mean``, ``proximity/uncertainty``) since the last call."""
        logs, self._logs = self._logs, []
        return {key: float(np.mean([entry[key] for entry in logs])) for key in (logs[0] if logs else {})}


def find_proximity_wrapper(venv: VecEnv) -> VecGoalProximityReward:
    """The ``VecGoalProximityReward`` in the wrapper chain of ``venv`` (e.g. under a ``VecNormalize``)."""
    env = venv
    while True:
        if isinstance(env, VecGoalProximityReward):
            return env
        if not isinstance(env, VecEnvWrapper):
            raise ValueError("the training env has no VecGoalProximityReward wrapper")
        env = env.venv


class GoalProximityCallback(BaseCallback):
    """Algorithm 1's reward stages around SB3's learning: Eq. 1 (``reward_source.pretrain()``) when
    training starts (once per wrapper, with ``pretrain``), Eq. 2 (``reward_source.update``) on the
    transitions of each rollout when it ends. Logs ``proximity/*`` to SB3's logger."""

    def __init__(self, pretrain: bool = True, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.pretrain = pretrain
        self.updates = 0
        self.last_logs: dict[str, float] = {}
        self.pretrain_logs: dict[str, float] = {}

    def _init_callback(self) -> None:
        self.wrapper = find_proximity_wrapper(self.training_env)

    def _on_training_start(self) -> None:
        if self.pretrain and not self.wrapper.pretrained:
            self.pretrain_logs = self.wrapper.reward_source.pretrain()
            self.wrapper.pretrained = True
            for key, value in self.pretrain_logs.items():
                self.logger.record(key, value)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        rollout = self.wrapper.take_rollout()
        if rollout is None:
            return
        logs = {**self.wrapper.take_logs(), **self.wrapper.reward_source.update(rollout)}
        episodes = int(rollout.dones.sum())
        if episodes:
            logs["train/success_rate"] = float(rollout.success[rollout.dones].sum()) / episodes
        self.updates += 1
        self.last_logs = logs
        for key, value in logs.items():
            self.logger.record(key, value)


# --- the package's settings for SB3's PPO -------------------------------------------------------------


class GridCNN(BaseFeaturesExtractor):
    """The package's NAVIGATION CNN (``networks.GridEncoder``, appendix F.2) as an SB3 features
    extractor: one-hot grids (B, 19, 19, 4) -> (B, features)."""

    def __init__(self, observation_space: gym.spaces.Box, encoder: str = "spatial") -> None:
        cnn = GridEncoder(tuple(observation_space.shape), encoder)
        super().__init__(observation_space, cnn.features)
        self.cnn = cnn

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.cnn(observations)[0]


def policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    """SB3 ``ActorCriticPolicy`` settings for the package's policy network of ``config`` (its
    ``ppo.ActorCritic``): on grids the F.2 CNN (``GridCNN``, shared by actor and critic as
    ``policy.shared_encoder``) and two layers of 64 (ReLU) for each head, images not rescaled; on
    vectors 256-256 tanh MLPs and a state-independent log std starting at 0. PyTorch's default
    initialisation, as the package's (``ortho_init=False``)."""
    if config.policy.heads != "paper":
        raise ValueError(f"policy heads {config.policy.heads!r} have no SB3 equivalent here; use 'paper'")
    from goalprox_tutorial.tasks import get_task

    if len(get_task(config.task).state_shape) == 3:
        return {
            "features_extractor_class": GridCNN,
            "features_extractor_kwargs": {"encoder": config.policy.encoder},
            "share_features_extractor": config.policy.shared_encoder,
            "net_arch": {"pi": [64, 64], "vf": [64, 64]},
            "activation_fn": nn.ReLU,
            "normalize_images": False,
            "ortho_init": False,
        }
    return {"net_arch": {"pi": [256, 256], "vf": [256, 256]}, "activation_fn": nn.Tanh, "ortho_init": False}


class LinearDecay:
    """The package's learning-rate schedule as an SB3 schedule: ``lr * (1 - s / decay_steps)`` (not
    below 0) for the update after ``s`` steps; SB3 calls it with the fraction of ``total_steps``
    left, after each rollout of ``steps_per_update``."""

    def __init__(self, lr: float, decay_steps: int, total_steps: int, steps_per_update: int) -> None:
        self.lr, self.decay_steps = lr, decay_steps
        self.total_steps, self.steps_per_update = total_steps, steps_per_update

    def __call__(self, progress_remaining: float) -> float:
        done = round((1.0 - progress_remaining) * self.total_steps) - self.steps_per_update  # before this rollout
        return self.lr * max(1.0 - max(done, 0) / self.decay_steps, 0.0)


def ppo_kwargs(config: TrainConfig, total_steps: int | None = None) -> dict[str, Any]:
    """SB3 ``PPO`` settings for the PPO of ``config`` (Tables 2-3): rollout length, minibatches,
    epochs, gamma, GAE lambda, the ratio's clipping, coefficients, advantage normalisation (per
    minibatch in both), and the learning rate decaying over ``lr_schedule_steps`` (where ``anneal_lr``)
    of a run of ``total_steps`` (default ``config.total_steps``).

    The value loss differs in form: the package's is ``value_coef * 0.5 * max(unclipped, clipped)``
    squared errors (CleanRL's), SB3's ``vf_coef`` times the mean squared error of the value -- of the
    clipped value alone where ``clip_range_vf`` is set, which stops its gradient once the value has
    moved 0.2 from the old one. So ``vf_coef = value_coef / 2`` and no value clipping
    (``clip_range_vf=None``, SB3's default): the package's loss without its clipped term."""
    ppo = config.ppo
    steps_per_update = config.num_envs * config.num_steps
    total_steps = config.total_steps if total_steps is None else total_steps
    decay = config.lr_schedule_steps or total_steps
    lr = LinearDecay(ppo.learning_rate, decay, total_steps, steps_per_update) if ppo.anneal_lr else ppo.learning_rate
    return {
        "n_steps": config.num_steps,
        "batch_size": steps_per_update // ppo.minibatches,
        "n_epochs": ppo.epochs,
        "learning_rate": lr,
        "gamma": ppo.gamma,
        "gae_lambda": ppo.gae_lambda,
        "clip_range": ppo.clip_coef,
        "clip_range_vf": None,
        "ent_coef": ppo.entropy_coef,
        "vf_coef": ppo.value_coef / 2,
        "max_grad_norm": ppo.max_grad_norm,
        "normalize_advantage": ppo.normalize_advantages,
    }


def normalized(venv: VecEnv, config: TrainConfig) -> VecEnv:
    """``venv`` in SB3's ``VecNormalize`` as ``config`` normalises: rewards by the running std of the
    discounted return (F.3, ``normalize_rewards``; not clipped, as the package's), states by running
    statistics (``policy.normalize_obs``, clipped at 10); ``venv`` itself where neither is on."""
    if not (config.normalize_rewards or config.policy.normalize_obs):
        return venv
    return VecNormalize(
        venv,
        norm_obs=config.policy.normalize_obs,
        norm_reward=config.normalize_rewards,
        gamma=config.ppo.gamma,
        clip_obs=10.0,
        clip_reward=np.inf,
    )


class SB3Policy:
    """An SB3 model as the package's ``evaluation.Policy``: ``act(states, deterministic)`` -> actions
    and log-probabilities, states normalised as in training where the training env was a
    ``VecNormalize`` (its statistics frozen here), continuous actions clipped to the action space as
    SB3 steps them. ``evaluation.goal_completion(SB3Policy(model), task, env_params)`` then plays
    the package's fixed evaluation episodes."""

    def __init__(self, model: Any) -> None:
        self.model = model
        env = model.get_env()
        self.normalizer = None
        while env is not None:
            if isinstance(env, VecNormalize):
                self.normalizer = env
                break
            env = env.venv if isinstance(env, VecEnvWrapper) else None

    @torch.no_grad()
    def act(self, states: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        obs = states.numpy()
        if self.normalizer is not None and self.normalizer.norm_obs:
            obs = self.normalizer.normalize_obs(obs)
        policy = self.model.policy
        distribution = policy.get_distribution(policy.obs_to_tensor(obs)[0])
        actions = distribution.get_actions(deterministic=deterministic)
        log_probs = distribution.log_prob(actions)
        space = self.model.action_space
        if isinstance(space, gym.spaces.Box):
            actions = actions.clamp(float(space.low.min()), float(space.high.max()))
        return actions.cpu(), log_probs.cpu()
