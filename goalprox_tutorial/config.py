"""Every setting of a training run, one frozen dataclass per concern, and the named protocols.

``TrainConfig`` holds the run (task, method, budget, rollouts, evaluation, compute) and one
section per component, each handed only its own: ``policy`` (the actor-critic, F.2), ``ppo``
(Table 2), ``proximity`` (the goal proximity function and its reward, Table 3),
``discriminator`` (GAIfO-s, GAIfO, GAIL), ``bc``, ``bco``, ``sqil``, ``goalgail`` and ``her`` (DDPG + HER).
The sections' dataclasses are in ``config_sections.py`` (importable from here); the checks of every
field's value are here (``validate``).

``TrainConfig.for_task(task, fast=...)`` is the one constructor: the task's Tables 2-3 settings
(``TASK_DEFAULTS`` over the NAVIGATION defaults), a ``preset`` of ``PRESETS``, then overrides.
Every field is a flag of ``python -m goalprox_tutorial train`` (``--proximity-lr`` for
``proximity.lr``), with the comments on the field as its help text.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from goalprox_tutorial.checks import check_int, check_real
from goalprox_tutorial.config_sections import (
    ACTIVATIONS,
    AGENT_DATA,
    DISCRIMINATOR_INPUTS,
    LABEL_KINDS,
    PROXIMITY_HEADS,
    PROXIMITY_LOSSES,
    SECTIONS,
    BCConfig,
    BCOConfig,
    DDPGConfig,  # noqa: F401 (re-exported: the DDPG + HER learners read it from here)
    DiscriminatorConfig,
    GoalGAILConfig,
    HERConfig,
    PolicyConfig,
    ProximityConfig,
    SQILConfig,
)
from goalprox_tutorial.fieldhelp import document_fields, field_help  # noqa: F401 (field_help re-exported)
from goalprox_tutorial.networks import ENCODERS
from goalprox_tutorial.ppo import ADVANTAGE_SCOPES, OBS_STATS_UPDATES, POLICY_HEADS, PPOConfig
from goalprox_tutorial.presets import FAST, PRESET_TASKS, PRESETS, TASK_DEFAULTS
from goalprox_tutorial.tasks import TASKS, fetch, get_task

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
DISCRIMINATOR_METHODS = ("gaifo-s", "gaifo", "gail")  # reward sources in baselines/discriminators.py
CONTROL_METHODS = ("bfs-oracle", "task-reward")  # PPO on a reward that is not learned: no demonstrations
PPO_METHODS = ("goalprox", *DISCRIMINATOR_METHODS, *CONTROL_METHODS)
METHODS = (*PPO_METHODS, "bc", "bco", "sqil", "goalgail", "ddpg-her")  # the last five have trainers of their own
PRECISIONS = ("fp32", "bf16")
DEVICES = ("cpu", "auto", "cuda")  # TrainConfig.device; devices.resolve_device picks the torch.device
SEED_LIMIT = 2**31 // 10_000  # a run resets its environments with seed * 10_000, which must fit in 32 bits


def setting_name(knob: str, value: float) -> str:
    """A setting as the results and demonstrations are named: ``"cov0.25"`` for coverage 0.25,
    ``"noise1.75"`` for noise 1.75."""
    return f"cov{float(value)}" if knob == "coverage" else f"noise{float(value)}"


# the sections each method reads (the rest of a config does not enter its runs)
METHOD_SECTIONS: dict[str, tuple[str, ...]] = {
    "goalprox": ("policy", "ppo", "proximity"),
    **{method: ("policy", "ppo", "discriminator") for method in ("gaifo-s", "gaifo", "gail")},
    "bfs-oracle": ("policy", "ppo"),
    "task-reward": ("policy", "ppo"),
    "bc": ("policy", "bc"),
    "bco": ("policy", "bc", "bco"),
    "sqil": ("sqil",),
    "goalgail": ("goalgail",),
    "ddpg-her": ("her",),
}


@dataclass(frozen=True)
class TrainConfig:
    """Every setting of a training run: the run's own, then one section per component.
    Defaults: NAVIGATION, Tables 2 and 3 of the paper; other tasks: ``TrainConfig.for_task``."""

    # --- what to learn
    task: str = "navigation"  # navigation, maze2d, fetch_push, fetch_pick, ant_reach or hand_rotate
    # the task whose Tables 2-3 defaults the other fields started from (``for_task`` sets it):
    # validate() refuses TrainConfig(task="maze2d"), which would hold NAVIGATION's settings
    settings_of: str = "navigation"
    # the method (bfs-oracle: PPO on the true BFS distance, a control; task-reward: PPO on the
    # task's own reward, ANT REACH's expert or FETCH's sparse success; ddpg-her: DDPG + HER on the task's success)
    method: str = "goalprox"
    coverage: float = 0.25  # NAVIGATION, MAZE2D: of the demonstrations; training and evaluation use 1.0
    noise: float = 1.0  # FETCH: factor of the training and evaluation episodes; demonstrations use 1.0
    demos: str = ""  # demonstration directory; "" = data/demos/<task>_<setting of the demonstrations>[_<layout>]
    # FETCH's state: "paper" (the paper's text: goal - object, gripper - object, joints) or "authors"
    # (their code's absolute positions, fetch.AUTHORS_STATE_LAYOUT; demonstrations collected with it)
    state_layout: str = "paper"
    # ANT REACH's training episodes (not evaluation) also end when the ant is unhealthy: too low,
    # too high or upside down (ant.unhealthy; the authors' expert check, switched off in their code)
    terminate_unhealthy: bool = False
    # ANT REACH: the initial-state noise also on the goal marker's free joint (its height and
    # orientation), as the authors' code adds it to every entry of qpos; the paper: joint angles only
    marker_noise: bool = False
    # NAVIGATION: the agent drawn over the goal in the goal-reached state (no goal visible there), as
    # MiniGrid's FullyObsWrapper in the authors' code; demonstrations re-encoded the same way at load
    agent_over_goal: bool = False
    seed: int = 0  # of the networks, the sampling and the training environments
    # environment steps, at most: a run takes whole rollouts (num_envs x num_steps; SQIL, GoalGAIL, DDPG + HER:
    # num_envs), floor(total_steps / rollout) of them, and says so where that is fewer (training.budget_steps)
    total_steps: int = 2_000_000
    # PPO's learning rate decays linearly to 0 over this many steps (0 = over total_steps). The
    # paper's runs are 5M steps long (authors' code: --num-env-steps 5e6), so a shorter run here is
    # the first part of the paper's run: at 2M steps its learning rate is still 60%.
    lr_schedule_steps: int = 5_000_000
    # a finished run whose policy (weights and observation statistics) this run starts from, for a
    # second training stage with a fresh learning-rate schedule; "" = a freshly initialised policy
    init_policy: str = ""
    variant: str = ""  # a named variant of the method, e.g. "authors": results go to <method>+<variant>
    max_steps: int = 50  # training episode length (Table 1; the authors' code used 100)
    eval_max_steps: int = 0  # evaluation episode length; 0 = the task's Table 1 length (like for like)
    # --- rollouts (Table 2: 4,096 transitions per update)
    num_envs: int = 32  # environments stepped together
    num_steps: int = 128  # steps of each environment per rollout (one policy update)
    # the reward learner's agent data (goal proximity and discriminators): as the authors' code,
    # agent states after an episode's first success stay out (matters on MAZE2D only: its episodes
    # go on at the goal; the other tasks end there)
    cut_agent_at_goal: bool = True
    reward_update_first: bool = False  # update the reward source before rewarding the rollout (authors)
    normalize_rewards: bool = True  # by the running std of the discounted return (F.3)
    # --- evaluation
    eval_interval: int = 10  # policy updates between evaluations
    eval_episodes: int = 200  # fixed evaluation episodes (the same seeds every time)
    # --- compute
    precision: str = "fp32"  # "bf16" runs the networks under bfloat16 autocast (fast on AMX CPUs)
    # torch threads of the run: 1 by default, as the notebooks and sweeps, so a seed gives the same numbers
    # on every machine (a thread count changes the rounding) and a busy machine slows a run instead of
    # stalling it; 0 = keep torch's setting (one per core), faster alone on a machine with many cores
    torch_threads: int = 1
    # where the networks and every update run: "cpu" (the default: the same numbers on every machine, and what
    # a config.json without this field ran on), "cuda" (an error where there is none) or "auto" (CUDA where
    # there is one, else the CPU: the same numbers as "cpu"). The environments always step on the CPU
    device: str = "cpu"
    # --- the components
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    proximity: ProximityConfig = field(default_factory=ProximityConfig)
    discriminator: DiscriminatorConfig = field(default_factory=DiscriminatorConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    bco: BCOConfig = field(default_factory=BCOConfig)
    sqil: SQILConfig = field(default_factory=SQILConfig)
    goalgail: GoalGAILConfig = field(default_factory=GoalGAILConfig)
    her: HERConfig = field(default_factory=HERConfig)

    @classmethod
    def for_task(cls, task: str = "navigation", fast: bool = False, preset: str = "", **overrides: Any) -> TrainConfig:
        """Tables 2-3 for ``task`` (its episode length, ``TASK_DEFAULTS`` over the NAVIGATION
        defaults), ``FAST``'s few-minute budget if ``fast``, then a ``preset`` of ``PRESETS``
        (which names the variant), then ``overrides``: run fields by name, sections as dicts of
        their fields (``proximity={"lr": 3e-4}``) merged over the task's."""
        spec = get_task(task)
        if preset and preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
        if preset and task not in PRESET_TASKS.get(preset, (task,)):
            raise ValueError(f"preset {preset!r} is defined for {PRESET_TASKS[preset]}, not {task!r}")
        layers = (
            {"task": task, "settings_of": task, "max_steps": spec.default_max_steps},
            TASK_DEFAULTS.get(task, {}),
            FAST if fast else {},
            {**PRESETS.get(preset, {}), "variant": preset},
            overrides,
        )
        merged: dict[str, Any] = {}
        for layer in layers:
            for name, value in layer.items():
                if name in SECTIONS:
                    value = dataclasses.asdict(value) if dataclasses.is_dataclass(value) else dict(value)
                    value = {**merged.get(name, {}), **value}
                merged[name] = value
        return cls.from_dict(merged)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        """The config of ``values`` (``to_dict``'s layout: sections as dicts); an unknown name is a
        ``ValueError`` naming the fields there are."""
        run_fields = {f.name for f in dataclasses.fields(cls)} - set(SECTIONS)
        unknown = sorted(set(values) - run_fields - set(SECTIONS))
        if unknown:
            raise ValueError(f"unknown setting {unknown[0]!r}; expected one of {sorted(run_fields | set(SECTIONS))}")
        built = {name: value for name, value in values.items() if name in run_fields}
        for name, section in SECTIONS.items():
            given = values.get(name, {})
            if isinstance(given, section):
                built[name] = given
                continue
            names = {f.name for f in dataclasses.fields(section)}
            unknown = sorted(set(given) - names)
            if unknown:
                raise ValueError(f"unknown setting {name}.{unknown[0]}; expected one of {sorted(names)}")
            built[name] = section(**given)
        return cls(**built)

    @property
    def knob(self) -> str:
        """The task's generalisation setting: "coverage" or "noise"."""
        return get_task(self.task).knob

    @property
    def setting(self) -> str:
        """The run's setting as the results layout names it: ``"cov0.25"`` or ``"noise1.75"``."""
        return setting_name(self.knob, getattr(self, self.knob))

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
        layout = {} if self.state_layout == "paper" else {"state_layout": self.state_layout}
        unhealthy = {"terminate_unhealthy": True} if self.terminate_unhealthy and not evaluation else {}
        marker = {"marker_noise": True} if self.marker_noise else {}
        drawn = {"agent_over_goal": True} if self.agent_over_goal else {}
        return {"max_steps": max_steps, **knob, **layout, **unhealthy, **marker, **drawn}

    def demos_path(self) -> Path:
        if self.demos:
            return Path(self.demos)
        spec = get_task(self.task)
        demonstrated = getattr(self, self.knob) if spec.demo_setting is None else spec.demo_setting
        layout = "" if self.state_layout == "paper" else f"_{self.state_layout}"
        return PACKAGE_ROOT / "data" / "demos" / f"{self.task}_{setting_name(self.knob, demonstrated)}{layout}"

    def validate(self) -> None:
        """Raise ``ValueError`` for the first bad setting: one line naming the field and what it may be."""
        spec = get_task(self.task)
        if self.settings_of != self.task:
            raise ValueError(
                f"this config holds {self.settings_of}'s settings for task {self.task!r}; "
                f"build it with TrainConfig.for_task({self.task!r}, ...)"
            )
        other = "noise" if spec.knob == "coverage" else "coverage"  # the knob this task does not have
        for name, value, default in _flat_fields(self):
            _check_field(name, value, default)
            if name == other and value != default:
                raise ValueError(f"{self.task} has no {other} knob (its knob is {spec.knob}); got {other}={value}")
        spec.check_setting(getattr(self, spec.knob))
        if self.state_layout != "paper" and self.state_layout not in (spec.state_layouts or {}):
            raise ValueError(
                f"state_layout {self.state_layout!r} is not one of {self.task}'s: "
                f"{list(spec.state_layouts or ['paper'])}"
            )
        if self.terminate_unhealthy and not spec.ends_unhealthy:
            tasks = [name for name, task in TASKS.items() if task.ends_unhealthy]
            raise ValueError(f"terminate_unhealthy is for {tasks} only; {self.task}'s episodes have no unhealthy end")
        if self.agent_over_goal and (self.task != "navigation" or self.method == "bfs-oracle"):
            raise ValueError(
                f"agent_over_goal is for NAVIGATION's learned rewards only (its grid encoding); got {self.task} "
                f"with {self.method}"
            )
        if self.marker_noise and self.task != "ant_reach":
            raise ValueError(f"marker_noise is for ANT REACH only (its goal marker); {self.task} has none")
        if self.proximity.with_success and (self.proximity.action_input or self.proximity.loss != "regression"):
            raise ValueError(
                "proximity.with_success labels agent states for Eq. 2's regression: not with action_input or ranking"
            )
        if self.proximity.action_input and self.proximity.agent_data != "acted":
            raise ValueError(
                "proximity.action_input needs proximity.agent_data='acted' (the actions of the states acted in)"
            )
        policy_inputs = self.discriminator.inputs == "policy"
        if self.method in DISCRIMINATOR_METHODS and policy_inputs and not self.policy.normalize_obs:
            raise ValueError(
                "discriminator.inputs='policy' reads the policy's running state statistics, which "
                "policy.normalize_obs=False does not keep; use 'raw' or 'expert'"
            )
        if self.goalgail.clip_targets:  # its reward adds log D, so its Q is not in [0, 1]
            raise ValueError(
                "goalgail.clip_targets must be False: [0, 1] is the range of Q of reached(s') alone, "
                "and goalgail's reward adds log D"
            )
        rollout = self.num_envs * self.num_steps
        if self.total_steps < rollout:
            raise ValueError(
                f"total_steps={self.total_steps} is less than one rollout "
                f"({self.num_envs} envs x {self.num_steps} steps)"
            )
        if self.ppo.minibatches > rollout:
            raise ValueError(
                f"ppo.minibatches must be in [1, num_envs x num_steps = {rollout}], got {self.ppo.minibatches}"
            )

    def to_dict(self) -> dict[str, Any]:
        """Every value, sections as dicts (``config.json``; ``from_dict`` reads it back)."""
        return dataclasses.asdict(self)


# --- checks -----------------------------------------------------------------------------------

CHOICES: dict[str, tuple[str, ...]] = {
    "task": tuple(TASKS),
    "method": METHODS,
    "precision": PRECISIONS,
    "device": DEVICES,
    "state_layout": tuple(fetch.STATE_LAYOUTS),
    "policy.encoder": ENCODERS,
    "policy.heads": POLICY_HEADS,
    "policy.obs_stats_update": OBS_STATS_UPDATES,
    "ppo.advantage_scope": ADVANTAGE_SCOPES,
    "proximity.encoder": ENCODERS,
    "proximity.head": PROXIMITY_HEADS,
    "proximity.loss": PROXIMITY_LOSSES,
    "proximity.agent_data": AGENT_DATA,
    "proximity.label_kind": LABEL_KINDS,
    "discriminator.encoder": ENCODERS,
    "discriminator.inputs": DISCRIMINATOR_INPUTS,
    "bco.inverse_encoder": ENCODERS,
    "goalgail.activation": ACTIVATIONS,
    "her.activation": ACTIVATIONS,
}
# integer fields are >= 1 except these (0 means "none" or "a default"); the seed is [0, SEED_LIMIT)
INTEGER_LOWER = {
    "proximity.pretrain_epochs": 0,
    "lr_schedule_steps": 0,
    "eval_max_steps": 0,
    "torch_threads": 0,
    "goalgail.random_steps": 0,
    "her.random_steps": 0,
}
# every float field: (low, high or None, which ends are open) -- "(]" is low < value <= high
REAL_RANGES: dict[str, tuple[float, float | None, str]] = {
    "coverage": (0, 1, "(]"),
    "noise": (0, None, "[)"),  # and the task's own check (FETCH: > 0)
    "ppo.learning_rate": (0, None, "()"),
    "ppo.gamma": (0, 1, "(]"),
    "ppo.gae_lambda": (0, 1, "(]"),
    "ppo.clip_coef": (0, None, "()"),
    "ppo.value_coef": (0, None, "[)"),
    "ppo.entropy_coef": (0, None, "[)"),
    "ppo.max_grad_norm": (0, None, "()"),
    "proximity.lr": (0, None, "()"),
    "proximity.online_lr": (0, None, "[)"),
    "proximity.delta": (0, 1, "(]"),
    "proximity.uncertainty_coef": (0, None, "[)"),
    "proximity.step_penalty": (0, None, "[)"),
    "discriminator.lr": (0, None, "()"),
    "bc.lr": (0, None, "()"),
    "bc.validation_fraction": (0, 1, "()"),
    "bco.alpha": (0, 1, "[]"),  # 0: BCO(0), no rounds after the first
    "bco.inverse_lr": (0, None, "()"),
    "sqil.lr": (0, None, "()"),
    "sqil.temperature": (0, None, "()"),
    "sqil.target_tau": (0, 1, "(]"),
    "sqil.gamma": (0, 1, "(]"),
    **{
        f"{section}.{name}": limits
        for section in ("goalgail", "her")
        for name, limits in {
            "actor_lr": (0, None, "()"),
            "critic_lr": (0, None, "()"),
            "tau": (0, 1, "(]"),
            "gamma": (0, 1, "(]"),
            "random_probability": (0, 1, "[]"),
            "action_noise": (0, None, "[)"),
            "relabel_probability": (0, 1, "[]"),
            "policy_updates_per_step": (0, None, "()"),
            "action_penalty": (0, None, "[)"),
        }.items()
    },
    "goalgail.discriminator_lr": (0, None, "()"),
    "goalgail.reward_weight": (0, None, "[)"),
    "goalgail.discriminator_updates_per_step": (0, None, "()"),
}


def _flat_fields(config: TrainConfig) -> list[tuple[str, Any, Any]]:
    """(dotted name, value, default) of every field of ``config`` and its sections."""
    rows = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name in SECTIONS:
            if not isinstance(value, SECTIONS[f.name]):
                raise ValueError(f"{f.name} must be a {SECTIONS[f.name].__name__}, got {type(value).__name__}")
            rows += [(f"{f.name}.{g.name}", getattr(value, g.name), g.default) for g in dataclasses.fields(value)]
        else:
            rows.append((f.name, value, f.default))
    return rows


def _check_field(name: str, value: Any, default: Any) -> None:
    """Raise unless ``value`` is allowed for the field ``name`` whose default is ``default``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be True or False, got {value!r}")
    elif isinstance(default, int):
        high = SEED_LIMIT if name == "seed" else None
        check_int(name, value, INTEGER_LOWER.get(name, 0 if name == "seed" else 1), high)
    elif isinstance(default, float):
        check_real(name, value, *REAL_RANGES.get(name, (-math.inf, math.inf, "()")))
    elif name in CHOICES:
        if not isinstance(value, str) or value not in CHOICES[name]:
            raise ValueError(f"unknown {name} {value!r}; expected one of {list(CHOICES[name])}")
    elif not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {value!r}")


document_fields(TrainConfig, SECTIONS, CHOICES)  # help(TrainConfig), help(ProximityConfig), ... explain every field
