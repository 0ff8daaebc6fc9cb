"""What the discriminators of GAIfO-s, GAIfO and GAIL read (``discriminator.inputs``): on the vector
tasks by default the states normalised as the policy normalises its own input at that moment, the
expert's and the agent's alike, at the rewards of a rollout and at D's update; a resumed run comes
back with the same shared statistics; the expert-standardised and raw variants are presets."""

from __future__ import annotations

import pytest
import torch

from goalprox_tutorial import resume
from goalprox_tutorial.baselines.common import expert_transitions
from goalprox_tutorial.baselines.discriminators import DiscriminatorReward, discriminator_inputs
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.training import (
    algorithm1_iteration,
    load_trained,
    load_training_demos,
    make_learner,
    make_reward_source,
    train,
)

STATE = 6  # MAZE2D's state: position, velocity, goal


def maze2d(method: str, **overrides) -> TrainConfig:
    """A tiny MAZE2D run of ``method`` with today's defaults (D on the policy's normalised states)."""
    small = dict(num_envs=4, num_steps=16, eval_interval=1, eval_episodes=4, torch_threads=1, seed=3)
    return TrainConfig.for_task("maze2d", method=method, discriminator={"batch_size": 16}, **{**small, **overrides})


def as_the_policy_reads(method: str, model, states, next_states, actions) -> torch.Tensor:
    """D's input for (s, a, s') built from the policy's own normalisation of its input (``ActorCritic._inputs``)."""
    normalized = model._inputs  # the function the policy's forward passes call first
    if method == "gaifo-s":
        return normalized(next_states)
    if method == "gaifo":
        return torch.cat([normalized(states), normalized(next_states)], dim=-1)
    return torch.cat([normalized(states), actions.float().clamp(-1.0, 1.0)], dim=-1)  # gail: the action as it is


def rows_among(rows: torch.Tensor, candidates: torch.Tensor) -> bool:
    """Whether every row of ``rows`` (n, d) is exactly one of ``candidates`` (m, d)."""
    return bool((rows[:, None] == candidates[None]).all(-1).any(1).all())


def test_the_vector_tasks_default_to_the_policy_s_statistics_and_navigation_to_raw_planes():
    for task in ("maze2d", "fetch_push", "fetch_pick", "ant_reach", "hand_rotate"):
        config = TrainConfig.for_task(task, method="gaifo-s")
        assert config.discriminator.inputs == "policy" and config.policy.normalize_obs
    assert TrainConfig.for_task("navigation", method="gaifo-s").discriminator.inputs == "raw"
    with pytest.raises(ValueError, match="policy.normalize_obs=False"):
        TrainConfig.for_task("maze2d", method="gail", policy={"normalize_obs": False}).validate()
    TrainConfig.for_task("maze2d", method="goalprox", policy={"normalize_obs": False}).validate()  # D is not used


@pytest.mark.parametrize(
    "method, stats_update, update_first",
    [
        ("gaifo-s", "before_update", False),
        ("gaifo", "before_update", False),
        ("gail", "before_update", False),
        ("gaifo-s", "after_update", False),
        ("gail", "before_update", True),
        ("gaifo", "after_update", True),
    ],
)
def test_d_reads_the_states_as_the_policy_normalises_them_at_the_rewards_and_at_its_update(
    method, stats_update, update_first
):
    config = maze2d(method, reward_update_first=update_first, policy={"obs_stats_update": stats_update})
    learner = make_learner(config, torch.Generator().manual_seed(0))
    source, model = learner.reward_source, learner.model
    assert isinstance(source, DiscriminatorReward) and source.policy_stats is model.obs_rms  # shared, not copied
    expert = expert_transitions(load_training_demos(config))
    calls = []  # per call of rewards / update: its name, the statistics then, D's inputs expected, D's inputs seen

    def recording(name, method_of_source):
        def call(rollout):
            states, next_states = rollout.states.flatten(0, 1), rollout.next_states().flatten(0, 1)
            actions = rollout.actions.flatten(0, 1)
            with torch.no_grad():
                agent = as_the_policy_reads(method, model, states, next_states, actions)
                experts = as_the_policy_reads(method, model, expert.states, expert.next_states, expert.actions)
                mean, var = model.obs_rms.mean.float(), model.obs_rms.var.float()
                by_formula = ((next_states if method == "gaifo-s" else states) - mean) / torch.sqrt(var + 1e-8)
            assert torch.equal(agent[:, :STATE], by_formula.clamp(-10.0, 10.0))  # (s - mean) / sqrt(var + eps), clipped
            calls.append((name, model.obs_rms.mean.clone(), agent, experts, []))
            return method_of_source(rollout)

        return call

    source.rewards = recording("rewards", source.rewards)
    source.update = recording("update", source.update)
    source.network.register_forward_pre_hook(lambda _, args: calls[-1][-1].append(args[0].detach().clone()))
    for _ in range(2):
        algorithm1_iteration(learner)

    names = [call[0] for call in calls]
    assert names == (["update", "rewards"] if update_first else ["rewards", "update"]) * 2
    for name, _, agent, experts, seen in calls:
        assert seen
        if name == "rewards":  # every transition of the rollout, in order
            assert torch.equal(torch.cat(seen), agent)
        else:  # minibatches of expert transitions, then as many of the rollout's
            for inputs in seen:
                half = len(inputs) // 2
                assert rows_among(inputs[:half], experts) and rows_among(inputs[half:], agent)
    # which statistics: the rewards see those PPO's update normalises with; D's update, when it comes after
    # PPO's, sees those that have taken in the rollout (the same with "before_update", the next rollout's with
    # "after_update"); with the authors' order it comes before the rewards and sees theirs
    for i in (0, 2):
        (_, first, *_), (_, second, *_) = calls[i], calls[i + 1]
        same = stats_update == "before_update" or update_first
        assert torch.equal(first, second) == same
    assert not torch.equal(calls[-1][1], torch.zeros(STATE, dtype=torch.float64))  # the statistics moved


@pytest.mark.parametrize("method", ["gaifo-s", "gaifo", "gail"])
def test_far_off_states_are_clipped_as_the_policy_clips_them_and_actions_stay(method):
    config = maze2d(method)
    learner = make_learner(config, torch.Generator().manual_seed(0))
    source, model = learner.reward_source, learner.model
    model.obs_rms.update(torch.randn(500, STATE, dtype=torch.float64) * 3 + 1)
    expert = expert_transitions(load_training_demos(config))
    states, next_states, actions = expert.states[:32] + 1e3, expert.next_states[:32] + 1e3, expert.actions[:32]
    seen = []
    source.network.register_forward_pre_hook(lambda _, args: seen.append(args[0].detach().clone()))
    with torch.no_grad():  # D's logits of raw inputs, far off every state the policy has seen
        source.logits(discriminator_inputs(method, states, next_states, actions, 0))
    assert torch.equal(seen[0], as_the_policy_reads(method, model, states, next_states, actions))
    assert seen[0][:, :STATE].max() == 10.0
    if method == "gail":
        assert torch.equal(seen[0][:, STATE:], expert.actions[:32].float().clamp(-1, 1))


def test_a_discriminator_without_a_policy_reads_a_fresh_policy_s_statistics():
    config = maze2d("gaifo-s")
    source = make_reward_source(config, load_training_demos(config), torch.Generator().manual_seed(0))
    assert torch.equal(source.policy_stats.mean, torch.zeros(STATE, dtype=torch.float64))
    assert torch.equal(source.policy_stats.var, torch.ones(STATE, dtype=torch.float64))


def test_a_resumed_learner_shares_the_policy_s_restored_statistics(tmp_path):
    config = maze2d("gaifo")
    learner = make_learner(config, torch.Generator().manual_seed(0))
    for _ in range(2):
        algorithm1_iteration(learner)
    resume.save_resume_state(tmp_path, {"learner": resume.capture(learner)})  # through the file, as train's
    state = resume.load_resume_state(tmp_path)["learner"]
    fresh = make_learner(config, torch.Generator().manual_seed(0))
    assert not torch.equal(fresh.model.obs_rms.mean, learner.model.obs_rms.mean)
    resume.rebuilt(state, fresh)
    assert fresh.reward_source.policy_stats is fresh.model.obs_rms  # still the one object
    for name in ("mean", "var", "count"):
        assert torch.equal(getattr(fresh.model.obs_rms, name), getattr(learner.model.obs_rms, name))
    torch_rng = torch.get_rng_state()  # the policy samples from torch's global generator (resume.py keeps it apart)
    logs = algorithm1_iteration(learner)
    torch.set_rng_state(torch_rng)
    assert algorithm1_iteration(fresh) == logs  # and the next iteration is the same


def test_a_trained_discriminator_loads_with_the_policy_s_final_statistics(tmp_path):
    result = train(maze2d("gail", total_steps=2 * 4 * 16), tmp_path, progress=False)
    loaded = load_trained(tmp_path)
    assert loaded.reward_source.policy_stats is loaded.model.obs_rms
    for name in ("mean", "var", "count"):
        assert torch.equal(getattr(loaded.model.obs_rms, name), getattr(result.model.obs_rms, name))


@pytest.mark.parametrize(
    "preset, inputs, spectral_norm",
    [
        ("raw-inputs", "raw", False),
        ("standardized-inputs", "expert", False),
        ("spectral-norm-raw-inputs", "raw", True),
        ("spectral-norm-standardized", "expert", True),
        ("spectral-norm", "policy", True),
    ],
)
def test_the_input_variants_are_presets(preset, inputs, spectral_norm):
    for task in ("maze2d", "fetch_push"):
        config = TrainConfig.for_task(task, method="gaifo-s", preset=preset)
        assert (config.discriminator.inputs, config.discriminator.spectral_norm) == (inputs, spectral_norm)
        assert config.method_name == f"gaifo-s+{preset}"
    ant = TrainConfig.for_task("ant_reach", method="gaifo-s", preset="marker-noise-raw-inputs")
    assert ant.marker_noise and ant.discriminator.inputs == "raw"
    with pytest.raises(ValueError, match="not 'navigation'"):  # NAVIGATION's D reads raw planes already
        TrainConfig.for_task("navigation", method="gaifo-s", preset="raw-inputs")
