"""Every setting of a training run: ``TrainConfig`` (Tables 2-3 of the paper, per task) and the
named protocols of ``PRESETS``.

``TrainConfig.for_task(task)`` gives a task's settings, ``TrainConfig.fast`` a few-minute
version for notebooks and tests; every field is also a flag of ``python -m goalprox_tutorial train``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from goalprox_tutorial.networks import ENCODERS
from goalprox_tutorial.ppo import ADVANTAGE_SCOPES, POLICY_HEADS, PPOConfig
from goalprox_tutorial.tasks import get_task
from goalprox_tutorial.tasks.navigation import validate_coverage

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
DISCRIMINATOR_METHODS = ("gaifo-s", "gaifo", "gail")  # reward sources in baselines/discriminators.py
PPO_METHODS = ("goalprox", *DISCRIMINATOR_METHODS, "bfs-oracle")
METHODS = (*PPO_METHODS, "bc", "bco", "sqil")  # the last three have their own trainers in baselines/
AGENT_DATA = ("acted", "episodes")  # TrainConfig.agent_data
PROXIMITY_HEADS = ("paper", "code")  # TrainConfig.proximity_head; proximity.HEADS (proximity imports config)
LABEL_KINDS = ("exp", "linear")  # TrainConfig.label_kind
PRECISIONS = ("fp32", "bf16")  # TrainConfig.precision
PROXIMITY_LOSSES = ("regression", "ranking")  # TrainConfig.proximity_loss
SEED_LIMIT = 2**31 // 10_000  # a run resets its environments with seed * 10_000, which must fit in 32 bits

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
    "normalize_obs": True,
    "proximity_batch_size": 128,
    "online_samples": 4096,
    "discriminator_batch_size": 128,
    "ppo": {"learning_rate": 3e-4, "epochs": 10, "minibatches": 32, "entropy_coef": 0.001},
}
_FETCH = {
    **_CONTINUOUS,
    "noise": 1.75,
    "uncertainty_coef": 0.001,
    "eval_interval": 20,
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
# Runs with a preset are the variant ``<method>+<preset>`` in the results layout. "authors" is
# NAVIGATION's protocol (its 100-step episodes); other tasks refuse it. The other presets are the
# paper's ablations of goal proximity (Figure 8), one setting each, for every task.
PRESET_TASKS = {"authors": ("navigation",)}  # presets not named here apply to every task
PRESETS: dict[str, dict[str, Any]] = {
    "no-online": {"online_update": False},  # offline proximity only: Eq. 1, never Eq. 2
    "no-uncertainty": {"uncertainty_coef": 0.0},  # lambda = 0 in Eq. 5
    "linear": {"label_kind": "linear"},  # labels 1 - (T - t) / H instead of delta^(T - t)
    "no-pretrain": {"pretrain_epochs": 0},  # no offline pretraining (Eq. 1) before Algorithm 1's loop
    "ranking": {"proximity_loss": "ranking"},  # Eq. 6 instead of regression to delta^(T - t)
    "action-input": {"proximity_action_input": True},  # f(s, a): proximity of the state and the action taken
    "spectral-norm": {"spectral_norm": True},  # the discriminators' layers spectrally normalised (Figure 10)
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
    proximity_head: str = "paper"  # "paper": F.2 (grid: 64 ReLU); "code": the authors' (64 ReLU, 64 tanh, 64 tanh)
    proximity_lr: float = 1e-3
    proximity_batch_size: int = 32
    pretrain_epochs: int = 5
    online_update: bool = True  # Eq. 2 after every policy update; False: the offline function only (ablation)
    proximity_loss: str = "regression"  # "regression": Eqs. 1-2; "ranking": Eq. 6 (ablation, needs no delta)
    proximity_action_input: bool = False  # f(s, a) with the expert's actions (ablation; "acted" agent data only)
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
    def for_task(cls, task: str, ppo: dict[str, Any] | None = None, preset: str = "", **overrides: Any) -> TrainConfig:
        """Tables 2-3 for ``task`` (its episode length, ``TASK_DEFAULTS`` over the NAVIGATION
        defaults), then a ``preset`` of ``PRESETS`` (which names the variant), then ``overrides``;
        ``ppo`` overrides single PPO fields."""
        spec = get_task(task)
        if preset and preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
        if preset and task not in PRESET_TASKS.get(preset, (task,)):
            raise ValueError(f"preset {preset!r} is defined for {PRESET_TASKS[preset]}, not {task!r}")
        chosen = PRESETS.get(preset, {})
        task_settings = TASK_DEFAULTS.get(task, {})
        settings = {
            "max_steps": spec.default_max_steps,
            **task_settings,
            **chosen,
            "variant": preset,
            **overrides,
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
        """Raise ``ValueError`` for the first bad setting: one line naming the field and what it may be."""
        spec = get_task(self.task)
        if not isinstance(self.ppo, PPOConfig):
            raise ValueError(f"ppo must be a PPOConfig, got {type(self.ppo).__name__}")
        ppo = self.ppo
        _check_real("coverage", self.coverage, 0, 1, "(]")
        validate_coverage(self.coverage)
        _check_real("noise", self.noise, 0)  # a positive factor
        other = "noise" if spec.knob == "coverage" else "coverage"  # the knob this task does not have
        if getattr(self, other) != _FIELD_DEFAULTS[other]:
            raise ValueError(
                f"{self.task} has no {other} knob (its knob is {spec.knob}); got {other}={getattr(self, other)}"
            )
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; expected one of {list(METHODS)}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if self.agent_data not in AGENT_DATA:
            raise ValueError(f"unknown agent_data {self.agent_data!r}; expected one of {AGENT_DATA}")
        if self.proximity_action_input and self.agent_data != "acted":
            raise ValueError("proximity_action_input needs agent_data='acted' (the actions of the states acted in)")
        for name, value, choices in (
            ("label_kind", self.label_kind, LABEL_KINDS),
            ("encoder", self.encoder, ENCODERS),
            ("proximity_encoder", self.proximity_encoder, ENCODERS),
            ("policy_heads", self.policy_heads, POLICY_HEADS),
            ("proximity_head", self.proximity_head, PROXIMITY_HEADS),
            ("proximity_loss", self.proximity_loss, PROXIMITY_LOSSES),
            ("ppo.advantage_scope", ppo.advantage_scope, ADVANTAGE_SCOPES),
        ):
            if not isinstance(value, str) or value not in choices:
                raise ValueError(f"unknown {name} {value!r}; expected one of {list(choices)}")
        for name in ("demos", "variant"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"{name} must be a string, got {getattr(self, name)!r}")
        for prefix, config in (("", self), ("ppo.", ppo)):
            for f in dataclasses.fields(config):
                if isinstance(f.default, bool) and not isinstance(getattr(config, f.name), bool):
                    raise ValueError(f"{prefix}{f.name} must be True or False, got {getattr(config, f.name)!r}")
        for name in (
            "total_steps",
            "max_steps",
            "num_envs",
            "num_steps",
            "ensemble_size",
            "proximity_batch_size",
            "online_samples",
            "agent_buffer_size",
            "discriminator_batch_size",
            "bc_batch_size",
            "bc_patience",
            "bc_max_epochs",
            "bco_pre_steps",
            "bco_inverse_batch_size",
            "sqil_batch_size",
            "sqil_buffer_size",
            "eval_interval",
            "eval_episodes",
        ):
            _check_int(name, getattr(self, name), 1)
        _check_int("ppo.epochs", ppo.epochs, 1)
        _check_int("ppo.minibatches", ppo.minibatches, 1)
        for name in ("pretrain_epochs", "lr_schedule_steps", "eval_max_steps", "torch_threads"):  # 0 = a default
            _check_int(name, getattr(self, name), 0)
        _check_int("seed", self.seed, 0, SEED_LIMIT)
        for name, value, low, high, bounds in (
            ("delta", self.delta, 0, 1, "(]"),
            ("uncertainty_coef", self.uncertainty_coef, 0, None, "[)"),
            ("proximity_lr", self.proximity_lr, 0, None, "()"),
            ("discriminator_lr", self.discriminator_lr, 0, None, "()"),
            ("bc_lr", self.bc_lr, 0, None, "()"),
            ("bc_validation_fraction", self.bc_validation_fraction, 0, 1, "()"),
            ("bco_alpha", self.bco_alpha, 0, 1, "[]"),  # 0: BCO(0), no rounds after the first
            ("bco_inverse_lr", self.bco_inverse_lr, 0, None, "()"),
            ("sqil_lr", self.sqil_lr, 0, None, "()"),
            ("sqil_temperature", self.sqil_temperature, 0, None, "()"),
            ("sqil_target_tau", self.sqil_target_tau, 0, 1, "(]"),
            ("ppo.learning_rate", ppo.learning_rate, 0, None, "()"),
            ("ppo.gamma", ppo.gamma, 0, 1, "(]"),
            ("ppo.gae_lambda", ppo.gae_lambda, 0, 1, "(]"),
            ("ppo.clip_coef", ppo.clip_coef, 0, None, "()"),
            ("ppo.value_coef", ppo.value_coef, 0, None, "[)"),
            ("ppo.entropy_coef", ppo.entropy_coef, 0, None, "[)"),
            ("ppo.max_grad_norm", ppo.max_grad_norm, 0, None, "()"),
        ):
            _check_real(name, value, low, high, bounds)
        for prefix, config in (("", self), ("ppo.", ppo)):  # any float field not checked above: finite
            for f in dataclasses.fields(config):
                if isinstance(f.default, float):
                    _check_real(prefix + f.name, getattr(config, f.name), -math.inf, math.inf)
        rollout = self.num_envs * self.num_steps
        if self.total_steps < rollout:
            raise ValueError(
                f"total_steps={self.total_steps} is less than one rollout "
                f"({self.num_envs} envs x {self.num_steps} steps)"
            )
        if ppo.minibatches > rollout:
            raise ValueError(f"ppo.minibatches must be in [1, num_envs x num_steps = {rollout}], got {ppo.minibatches}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_FIELD_DEFAULTS = {f.name: f.default for f in dataclasses.fields(TrainConfig)}


def _shown(value: Any) -> str:
    return str(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else repr(value)


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> None:
    """Raise unless ``value`` is an integer >= ``low`` (and < ``high``)."""
    integer = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if integer and low <= value and (high is None or value < high):
        return
    allowed = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high})"
    raise ValueError(f"{name} must be {allowed}, got {_shown(value)}")


def _check_real(name: str, value: Any, low: float, high: float | None = None, bounds: str = "()") -> None:
    """Raise unless ``value`` is a finite number between ``low`` and ``high`` (None: no upper bound),
    each end open or closed as ``bounds`` says: "(]" is low < value <= high."""
    if high is None:
        allowed = f"{'>' if bounds[0] == '(' else '>='} {low:g}"
    elif math.isinf(low) and math.isinf(high):
        allowed = ""
    else:
        allowed = f"in {bounds[0]}{low:g}, {high:g}{bounds[1]}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number {allowed}".rstrip() + f", got {_shown(value)}")
    above = value > low if bounds[0] == "(" else value >= low
    below = high is None or (value < high if bounds[1] == ")" else value <= high)
    if not (above and below):
        raise ValueError(f"{name} must be {allowed}, got {_shown(value)}")
