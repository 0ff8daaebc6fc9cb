"""The sections of a ``TrainConfig`` (``config.py``): one frozen dataclass per component, each
handed only its own, and ``SECTIONS``, their names in a config. ``policy`` (the actor-critic,
F.2), ``ppo`` (Table 2; ``ppo.PPOConfig``), ``proximity`` (the goal proximity function and its
reward, Table 3), ``discriminator`` (GAIfO-s, GAIfO, GAIL), ``bc``, ``bco``, ``sqil``, ``goalgail``
and ``her`` (DDPG + HER). The comments on the fields are their help (``fieldhelp``); the checks of
their values are ``config.py``'s, and every name here is importable from there.
"""

from __future__ import annotations

from dataclasses import dataclass

from goalprox_tutorial.ppo import PPOConfig

AGENT_DATA = ("acted", "episodes")  # ProximityConfig.agent_data
PROXIMITY_HEADS = ("paper", "code")
LABEL_KINDS = ("exp", "linear")
PROXIMITY_LOSSES = ("regression", "ranking")
DISCRIMINATOR_INPUTS = ("policy", "expert", "raw")  # DiscriminatorConfig.inputs
ACTIVATIONS = ("tanh", "relu")  # of the DDPG networks (goalgail, her)


@dataclass(frozen=True)
class PolicyConfig:
    """The actor-critic (appendix F.2); PPO's own settings are ``TrainConfig.ppo``."""

    # "spatial": the authors' CNN (2x2 convolutions, stride 1, 7x7x64); "strided": F.2 as printed
    encoder: str = "spatial"
    shared_encoder: bool = True  # actor and critic share the CNN encoder
    heads: str = "paper"  # "paper": F.2 (two FC 64 per head); "code": the authors' (FC 64 + linear heads)
    normalize_obs: bool = False  # running state normalisation (Table 2: off for NAVIGATION)
    # when the running state statistics take in a rollout: "before_update" (PPO's clip, against the stored
    # log-probabilities, then bounds their shift too; evidence: data/diagnostics/fetch_push/obs_stats_order/)
    # or "after_update" (PPO starts at ratio 1; the shift comes after the clip). A config.json without
    # this field reads as "after_update" (compat.fill_unrecorded), the order of the package's
    # versions just before this setting existed; without normalize_obs, as the default
    obs_stats_update: str = "before_update"


@dataclass(frozen=True)
class ProximityConfig:
    """The goal proximity function f, its training (Eqs. 1, 2, 6) and its reward (Eq. 5): Table 3."""

    ensemble_size: int = 5  # members of the ensemble (Table 3)
    encoder: str = "spatial"  # as policy.encoder
    head: str = "paper"  # "paper": F.2 (grid: 64 ReLU); "code": the authors' (64 ReLU, 64 tanh, 64 tanh)
    lr: float = 1e-3  # Adam's learning rate (Table 3)
    online_lr: float = 0.0  # Adam's learning rate of the online update (Eq. 2); 0 = lr, as the authors' code
    batch_size: int = 32  # expert states per minibatch, with as many agent states online (Table 3)
    pretrain_epochs: int = 5  # offline pretraining on Eq. 1 (0: none, the ablation)
    online_update: bool = True  # Eq. 2 after every policy update; False: the offline function only (ablation)
    loss: str = "regression"  # "regression": Eqs. 1-2; "ranking": Eq. 6 (ablation, needs no delta)
    action_input: bool = False  # f(s, a) with the expert's actions (ablation; "acted" agent data only)
    # expert and agent states per online update, in minibatches of batch_size: NAVIGATION's 32 is one Adam
    # step per policy update (Table 3's one update of batch 32); the authors' code drew 128, four steps
    # (preset "authors-online"), which flattens f for goals no demonstration reached (notebook 04;
    # evidence: data/diagnostics/navigation/online_update/)
    online_samples: int = 32
    agent_buffer_size: int = 4096  # Table 3; the authors' code kept 10,000
    # Eq. 2's agent data: "acted" = every state the agent acted in, from each rollout; "episodes" =
    # whole finished episodes including their final state s_T, all labelled 0 (authors' prox_func.py)
    agent_data: str = "acted"
    agent_sample_replacement: bool = True  # the authors drew agent states without replacement
    expert_sample_replacement: bool = True  # the authors drew Eq. 2's expert states without replacement
    # Eq. 2 labels the agent's successful episodes as the expert's (delta^(T - t), s_T included) and
    # draws half of its expert-side states from them (the authors' --pf-with-success; off in their
    # code and in the paper); only the agent's other episodes are labelled 0
    with_success: bool = False
    # labels delta^(T - t): 0.8 on NAVIGATION, a deviation from Table 3's 0.95 (preset "authors-online"
    # has 0.95; notebook 04, evidence: data/diagnostics/navigation/online_update/); 0.95 on the other
    # tasks (presets.TASK_DEFAULTS)
    delta: float = 0.8
    label_kind: str = "exp"  # "exp": delta^(T - t); "linear": 1 - (T - t) / H (ablation)
    uncertainty_coef: float = 0.01  # lambda of Eq. 5; 0.001 for FETCH
    clip: bool = True  # clip the ensemble mean to [0, 1] in the reward (Eq. 5, authors' code)
    uncertainty_unbiased: bool = False  # U as the unbiased std over members (authors' code: torch.std)
    # a constant subtracted from every step's reward after Eq. 5: the authors' "Ours" on HAND ROTATE
    # (--pf-reward-type nofinal_pen --pf-constant-penalty -0.005); 0 elsewhere
    step_penalty: float = 0.0


@dataclass(frozen=True)
class DiscriminatorConfig:
    """D of GAIfO-s, GAIfO and GAIL (Table 3: baselines lr 1e-4, batch 32 on NAVIGATION)."""

    encoder: str = "spatial"  # as policy.encoder, before D's hidden layer of 64
    lr: float = 1e-4  # Adam's learning rate
    batch_size: int = 32  # agent transitions per step, with as many expert ones
    spectral_norm: bool = False  # on every layer (Figure 10)
    # the states D reads: "policy" = normalised as the policy normalises its own input when D is called (the
    # policy's running mean and std, clipped to [-10, 10]; the actions stay as they are), the authors' GAIL,
    # GAIfO and GAIfO-s (--gail-state-norm on their normalised environment) and the default of the vector
    # tasks (presets.TASK_DEFAULTS); "expert" = standardised by the expert inputs' fixed mean and std, clipped
    # to [-10, 10] (preset "standardized-inputs"); "raw" = as they are (NAVIGATION's 0/1 planes; preset
    # "raw-inputs" elsewhere). A GAIfO-s, GAIfO or GAIL config.json without this field reads as what it ran
    # (compat.fill_unrecorded): "expert" where its standardize_inputs was true, else "raw"
    inputs: str = "raw"


@dataclass(frozen=True)
class BCConfig:
    """BC, and the policy step of BCO (F.3: 80/20 split, until the validation loss stops falling)."""

    lr: float = 3e-4  # Adam's learning rate (the paper gives none: Table 2's PPO rate)
    batch_size: int = 32  # expert pairs per minibatch (Table 3's NAVIGATION batch)
    validation_fraction: float = 0.2  # of the trajectories
    patience: int = 5  # epochs without a lower validation loss before stopping
    max_epochs: int = 200  # at most


@dataclass(frozen=True)
class BCOConfig:
    """BCO(alpha) (Torabi et al. 2018): random-policy steps, then rounds of alpha * pre_steps."""

    pre_steps: int = 200_000  # random-policy steps before the first inverse model
    alpha: float = 0.2  # 40k steps per round: about one PPO evaluation interval
    inverse_encoder: str = "spatial"  # of the inverse dynamics model, as policy.encoder
    inverse_lr: float = 1e-3  # Adam's learning rate of the inverse model
    inverse_batch_size: int = 256  # transitions per minibatch of the inverse model


@dataclass(frozen=True)
class SQILConfig:
    """SQIL (Reddy et al. 2020): one update per batched step of the num_envs environments."""

    lr: float = 3e-4  # Adam's learning rate (untuned, a usual one for Q-learning)
    batch_size: int = 128  # half expert, half agent: 4 samples per env step, as PPO's 4 epochs
    temperature: float = 0.1  # of the soft Bellman backup and the Boltzmann policy
    buffer_size: int = 100_000  # agent transitions, FIFO
    target_tau: float = 0.005  # Polyak averaging of the target network, per update
    gamma: float = 0.99  # discount, as PPO's


@dataclass(frozen=True)
class DDPGConfig:
    """DDPG with hindsight relabelling (HER), the learner GoalGAIL and ``ddpg-her`` share; the defaults
    are the authors' GoalGAIL code's."""

    actor_lr: float = 1e-4  # Adam's learning rate of the deterministic actor
    critic_lr: float = 1e-3  # Adam's learning rate of the critic
    tau: float = 0.001  # soft target updates, per actor-critic step
    gamma: float = 0.99  # discount
    batch_size: int = 64  # transitions per actor-critic step
    buffer_size: int = 1_000_000  # replay of finished episodes' transitions
    random_steps: int = 10_000  # environment steps of uniform random actions first
    random_probability: float = 0.3  # then per step: a uniform random action with this probability ...
    action_noise: float = 0.2  # ... else the actor's action plus Gaussian noise of this std
    relabel_probability: float = 0.8  # HER: a sampled transition gets a future goal of its episode
    policy_updates_per_step: float = 0.5  # actor-critic steps per environment step (F.3: every 2)
    hidden_layers: int = 2  # of the actor and the critic, 256 units each
    activation: str = "tanh"  # of the hidden layers: tanh or relu
    normalize_obs: bool = False  # states scaled by running mean and std (from the sampled batches), clipped to +-5
    action_penalty: float = 0.0  # the actor's loss adds this times the mean squared action
    clip_targets: bool = False  # the critic's targets clipped to [0, 1], the range of Q of reached(s') (ddpg-her only)


@dataclass(frozen=True)
class GoalGAILConfig(DDPGConfig):
    """GoalGAIL (Ding et al. 2019): DDPG + HER + a discriminator reward, as the authors' code ran it."""

    discriminator_lr: float = 1e-4  # Adam's learning rate of D(s, s')
    discriminator_batch: int = 128  # expert and as many agent transitions per discriminator step
    recent_episodes: int = 6  # the discriminator's agent data: the last finished agent episodes
    reward_weight: float = 0.1  # r = reached(s') + reward_weight * log D(s, s')
    discriminator_updates_per_step: float = 0.1  # discriminator steps per environment step (F.3: every 10)


@dataclass(frozen=True)
class HERConfig(DDPGConfig):
    """DDPG + HER on the task's sparse reward alone (``--method ddpg-her``, no demonstrations): how the
    authors trained their HAND ROTATE expert. Defaults: OpenAI baselines' HER (Plappert et al. 2018),
    its 19 workers' averaged batches of 256 every 2 x 50 x 19 steps as one batch of 1,024 every 20."""

    actor_lr: float = 1e-3  # Adam's learning rate of the deterministic actor
    critic_lr: float = 1e-3  # Adam's learning rate of the critic
    tau: float = 0.00125  # soft target updates, per actor-critic step (baselines: 0.05 after every 40 steps)
    gamma: float = 0.98  # discount
    batch_size: int = 1024  # transitions per actor-critic step
    random_steps: int = 0  # environment steps of uniform random actions first
    policy_updates_per_step: float = 0.05  # actor-critic steps per environment step
    hidden_layers: int = 3  # of the actor and the critic, 256 units each
    activation: str = "relu"  # of the hidden layers: tanh or relu
    normalize_obs: bool = True  # states scaled by running mean and std (from the sampled batches), clipped to +-5
    # the actor's loss adds this times the mean squared action: baselines' 1.0 on its Q of -1 per
    # step (Q in [-1 / (1 - gamma), 0]) is 1 - gamma = 0.02 on this Q of reached(s'), in [0, 1]
    action_penalty: float = 0.02
    # baselines clip their targets to Q's range, [-1 / (1 - gamma), 0]; this Q's is [0, 1]
    clip_targets: bool = True


SECTIONS: dict[str, type] = {
    "policy": PolicyConfig,
    "ppo": PPOConfig,
    "proximity": ProximityConfig,
    "discriminator": DiscriminatorConfig,
    "bc": BCConfig,
    "bco": BCOConfig,
    "sqil": SQILConfig,
    "goalgail": GoalGAILConfig,
    "her": HERConfig,
}
