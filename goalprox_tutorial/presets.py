"""Named settings over ``TrainConfig``'s NAVIGATION defaults, as nested dicts (sections as dicts
of their fields): each task's Tables 2-3 (``TASK_DEFAULTS``), the few-minute budget of notebooks
and tests (``FAST``), and the protocols of ``PRESETS`` (the authors' code, the paper's ablations).
``TrainConfig.for_task(task, fast=..., preset=...)`` applies them in this order."""

from __future__ import annotations

from typing import Any

# Tables 2 and 3 for the tasks other than NAVIGATION, whose settings are TrainConfig's defaults.
# PPO: Table 2's 3e-4 (NAVIGATION keeps the authors' 1e-3, see PPOConfig), 10 epochs x 32
# minibatches, entropy 0.001, state normalisation on. Proximity: batch 128, 4,096 expert and
# agent states per online update (authors' code), lambda 0.001 on FETCH; discriminators: batch
# 128. The default setting is the paper's main one (Figure 5): MAZE2D 50%, FETCH noise 1.75.
# FETCH evaluates every 20 updates (81,920 steps) instead of 10: it is physics-bound, and one
# evaluation (200 + 200 episodes of up to 60 steps) would otherwise be a large share of a run.
# FETCH's PPO learning rate is the authors' code's 1e-3 (as NAVIGATION's), not Table 2's 3e-4, with
# which goal proximity collapses on FETCH PUSH 1.75x (evidence: data/diagnostics/fetch_push/
# ppo_lr_3e-4_goalprox/).
# Normalised, the running state statistics take in each rollout before PPO's update (the default of
# config.PolicyConfig.obs_stats_update), so PPO's clipped ratio, taken against the log-probabilities
# the rollout was collected with, bounds the whole change of the policy, the statistics' shift
# included; updated after the update, that shift escapes the clip and goal proximity fails on FETCH
# more often (evidence: data/diagnostics/fetch_push/obs_stats_order/).
# The discriminators of GAIfO-s, GAIfO and GAIL read the states as the policy reads them, normalised by
# its running statistics (discriminator.inputs "policy"), as the authors' code ran them (their
# --gail-state-norm, on by default, reads their environment's normalised states); on FETCH PUSH the
# inputs' scale decides how well they do (RESULTS.md: FETCH PUSH's variants; REPRODUCTION.md).
_CONTINUOUS: dict[str, Any] = {
    "policy": {"normalize_obs": True},
    "proximity": {"batch_size": 128, "online_samples": 4096, "delta": 0.95},
    "discriminator": {"batch_size": 128, "inputs": "policy"},
    "ppo": {"learning_rate": 3e-4, "epochs": 10, "minibatches": 32, "entropy_coef": 0.001},
}
_FETCH: dict[str, Any] = {
    **_CONTINUOUS,
    "noise": 1.75,
    "eval_interval": 20,
    "proximity": {**_CONTINUOUS["proximity"], "uncertainty_coef": 0.001},
    "ppo": {**_CONTINUOUS["ppo"], "learning_rate": 1e-3},
}
# ANT REACH: rollouts of 16,000 steps (32 copies x 500 steps, 10 episodes each), proximity lr
# 1e-4 with 128 expert and 128 agent states per update from a FIFO of 16,000; noise 0.05 (Figure 5).
_ANT: dict[str, Any] = {
    **_CONTINUOUS,
    "noise": 0.05,
    "num_envs": 32,
    "num_steps": 500,
    "proximity": {**_CONTINUOUS["proximity"], "lr": 1e-4, "online_samples": 128, "agent_buffer_size": 16_000},
}
# HAND ROTATE: proximity lr 1e-4 (Table 3), the rest as MAZE2D's; noise 0.35 (Figure 5). It is
# physics-bound as FETCH is, so it evaluates every 20 updates too.
# Goal proximity's reward loses 0.005 per step, as the authors' command for "Ours" on this task
# (README of their code: --pf-reward-type nofinal_pen --pf-constant-penalty -0.005), the "negatively
# biased reward" the paper's appendix credits for how its agent solves HAND. Not in Tables 2-3; the
# command's --pf-reward-scale 1000 is left out (the reward is normalised by its return's std, which
# cancels a scale), as are its entropy and lambda of 1e-4 (Tables 2-3: 0.001 and 0.01). The preset
# "no-step-penalty" runs without it.
_HAND: dict[str, Any] = {
    **_CONTINUOUS,
    "noise": 0.35,
    "eval_interval": 20,
    "proximity": {**_CONTINUOUS["proximity"], "lr": 1e-4, "step_penalty": 0.005},
}
TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    "maze2d": {**_CONTINUOUS, "coverage": 0.5},
    "fetch_push": _FETCH,
    "fetch_pick": _FETCH,
    "ant_reach": _ANT,
    "hand_rotate": _HAND,
}
# TrainConfig.for_task(task, fast=True): a few minutes on 2 CPU cores, the first 300k steps of a
# full run (the same 5M-step learning-rate schedule), with smaller evaluations
FAST: dict[str, Any] = {"total_steps": 300_000, "eval_interval": 6, "eval_episodes": 100}

# The authors' public code (``goal_prox/main.py --alg dpf``, defaults of ``rl-toolkit/rlf/args.py``,
# ``goal_prox/method/prox_func.py``) where it differs from this package's defaults, each piece a
# field of its own: ``TrainConfig.for_task(task, preset="authors")``, ``train --preset authors``.
# Runs with a preset are the variant ``<method>+<preset>`` in the results layout. "authors" is
# NAVIGATION's protocol (its 100-step episodes); other tasks refuse it. The other presets are the
# paper's ablations of goal proximity (Figures 8-10), one setting each, for every task.
# "authors-state" is FETCH's state as the authors' code had it (absolute positions, no arm joints)
PRESET_TASKS = {  # others: every task
    "authors": ("navigation",),
    "authors-online": ("navigation",),
    "authors-state": ("fetch_push", "fetch_pick"),
    "no-step-penalty": ("hand_rotate",),
    "marker-noise": ("ant_reach",),
    "raw-inputs": tuple(TASK_DEFAULTS),  # the vector tasks: NAVIGATION's D reads its 0/1 planes as they are
    "spectral-norm-raw-inputs": tuple(TASK_DEFAULTS),
    "marker-noise-raw-inputs": ("ant_reach",),
}
PRESETS: dict[str, dict[str, Any]] = {
    "no-online": {"proximity": {"online_update": False}},  # offline proximity only: Eq. 1, never Eq. 2
    "no-uncertainty": {"proximity": {"uncertainty_coef": 0.0}},  # lambda = 0 in Eq. 5
    "linear": {"proximity": {"label_kind": "linear"}},  # labels 1 - (T - t) / H instead of delta^(T - t)
    "no-pretrain": {"proximity": {"pretrain_epochs": 0}},  # no offline pretraining (Eq. 1) before the loop
    "ranking": {"proximity": {"loss": "ranking"}},  # Eq. 6 instead of regression to delta^(T - t)
    "action-input": {"proximity": {"action_input": True}},  # f(s, a): proximity of the state and the action
    "spectral-norm": {"discriminator": {"spectral_norm": True}},  # D's layers spectrally normalised (Figure 10)
    # a Lipschitz bound is relative to the inputs' scale: spectral norm on standardised inputs, and
    # the control without it (on FETCH's raw states, in metres, D with spectral norm cannot separate)
    "spectral-norm-standardized": {"discriminator": {"spectral_norm": True, "inputs": "expert"}},
    "standardized-inputs": {"discriminator": {"inputs": "expert"}},  # by the expert's fixed mean and std
    # D on the raw states, as every GAIfO-s, GAIfO and GAIL run on the vector tasks was before their
    # default became the policy's normalised states (NAVIGATION's default), with spectral norm, on ANT
    # with the marker noise
    "raw-inputs": {"discriminator": {"inputs": "raw"}},
    "spectral-norm-raw-inputs": {"discriminator": {"spectral_norm": True, "inputs": "raw"}},
    "marker-noise-raw-inputs": {"marker_noise": True, "discriminator": {"inputs": "raw"}},
    "authors-state": {"state_layout": "authors"},  # FETCH: fetch.AUTHORS_STATE_LAYOUT, its own demonstrations
    "no-step-penalty": {"proximity": {"step_penalty": 0.0}},  # HAND: Eq. 5 alone, without the authors' 0.005 per step
    "marker-noise": {"marker_noise": True},  # ANT: the noise on the goal marker's pose too (the authors' code)
    # Figure 9: the discount of the labels delta^(T - t) (the default: 0.8 on NAVIGATION, 0.95 elsewhere)
    **{f"delta{delta}": {"proximity": {"delta": delta}} for delta in (0.8, 0.9, 0.95, 0.99)},
    # NAVIGATION's online update (Eq. 2) as the authors' code ran it and as this package's default was
    # until the online-update study: 128 expert and 128 agent states per policy update (four Adam
    # steps of 32 + 32) and labels 0.95^(T - t) (data/diagnostics/navigation/online_update/)
    "authors-online": {"proximity": {"online_samples": 128, "delta": 0.95}},
    "authors": {
        "max_steps": 100,  # fourrooms.py: max_steps=100 (Table 1: 50); evaluation stays at Table 1's 50
        "reward_update_first": True,  # module order [ProxFunc, PPO]
        "policy": {"heads": "code"},
        "proximity": {
            "online_samples": 128,  # four Adam steps of 32 + 32 states per policy update
            "delta": 0.95,
            "agent_data": "episodes",  # finished agent episodes with their final state s_T, all labelled 0
            "agent_buffer_size": 10_000,
            "agent_sample_replacement": False,
            "head": "code",
            "uncertainty_unbiased": True,
        },
        "ppo": {"bootstrap_truncation": False, "advantage_scope": "rollout"},
    },
}
