"""The pieces of the authors' protocol (``TrainConfig``'s preset "authors"), each on its own, and
the training-episode measure: each changes what it says and nothing else."""

import collections
import dataclasses
import re

import numpy as np
import pytest
import torch
from helpers import TINY as BASE
from helpers import numbered_rollout, overriding, tiny_config

from goalprox_tutorial.config import SECTIONS
from goalprox_tutorial.ppo import ActorCritic, PPOConfig, ppo_update
from goalprox_tutorial.proximity import ProximityEnsemble, ensemble_stats
from goalprox_tutorial.training import (
    PRESETS,
    FinishedEpisodes,
    StateBuffer,
    TrainConfig,
    collect_rollout,
    make_env,
    make_reward_source,
    train,
)

TINY = overriding(
    BASE, total_steps=3 * 8 * 16, discriminator={"encoder": "strided"}, bco={"inverse_encoder": "strided"}
)


def tiny(**overrides) -> TrainConfig:
    """The tiny NAVIGATION run with ``overrides`` (sections as dicts, merged over TINY's)."""
    return tiny_config(TINY, **overrides)


def test_finished_episodes_releases_whole_episodes_with_their_final_state():
    collector = FinishedEpisodes()
    first = numbered_rollout([[False, False], [False, True], [False, False]])
    released = collector.add(first, torch.ones(3, 2, dtype=torch.bool))
    # env 1 ended at t=1: s_0, s_1 and its final state; env 0 and env 1's new episode are held
    assert released[:, 0].tolist() == [100.0, 101.0, 1101.0]
    second = numbered_rollout([[True, False], [False, False], [False, False]], states=first.states + 10)
    released = collector.add(second, torch.ones(3, 2, dtype=torch.bool))
    # env 0's episode: its three states from the first rollout, then s at t=0 here, then its final state
    assert released[:, 0].tolist() == [0.0, 1.0, 2.0, 10.0, 1000.0]
    assert collector.pending[1][0][:, 0].tolist() == [102.0]  # env 1's running episode still held


def test_state_buffer_draws_without_replacement():
    buffer = StateBuffer(8)
    buffer.add(torch.arange(6.0)[:, None])
    drawn = buffer.sample(6, torch.Generator().manual_seed(0), replace=False)
    assert sorted(drawn[:, 0].tolist()) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    with pytest.raises(ValueError, match="without replacement"):
        buffer.sample(7, torch.Generator(), replace=False)


def test_unbiased_uncertainty_is_the_sample_std():
    predictions = torch.tensor([[0.0], [1.0], [2.0], [3.0], [4.0]])
    assert ensemble_stats(predictions).std.item() == pytest.approx(np.std([0, 1, 2, 3, 4]))
    assert ensemble_stats(predictions, unbiased=True).std.item() == pytest.approx(np.std([0, 1, 2, 3, 4], ddof=1))


def test_authors_proximity_head_has_three_hidden_layers():
    paper = ProximityEnsemble((19, 19, 4), members=2, head="paper")
    code = ProximityEnsemble((19, 19, 4), members=2, head="code")
    kinds = lambda net: [type(m).__name__ for m in net.net.head.layers]  # noqa: E731
    assert kinds(paper) == ["EnsembleLinear", "ReLU", "EnsembleLinear"]
    assert kinds(code) == [
        "EnsembleLinear",
        "ReLU",
        "EnsembleLinear",
        "Tanh",
        "EnsembleLinear",
        "Tanh",
        "EnsembleLinear",
    ]
    assert code(torch.zeros(3, 19, 19, 4)).shape == (2, 3)


def test_advantages_normalised_over_the_rollout_differ_from_per_minibatch():
    torch.manual_seed(0)
    states = torch.randn(64, 6)
    batch = {
        "states": states,
        "actions": torch.zeros(64, 2),
        "log_probs": torch.zeros(64),
        "advantages": torch.linspace(-1, 3, 64),
        "returns": torch.zeros(64),
        "values": torch.zeros(64),
    }
    import gymnasium as gym

    space = gym.spaces.Box(-1, 1, (2,))
    results = {}
    for scope in ("minibatch", "rollout"):
        torch.manual_seed(1)
        model = ActorCritic((6,), space)
        optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
        config = PPOConfig(epochs=1, minibatches=4, advantage_scope=scope)
        results[scope] = ppo_update(model, optimizer, batch, config, torch.Generator().manual_seed(0))
    assert results["minibatch"]["losses/value"] == pytest.approx(results["rollout"]["losses/value"])
    assert results["minibatch"]["losses/policy"] != pytest.approx(results["rollout"]["losses/policy"])
    with pytest.raises(ValueError, match="advantage_scope"):
        ppo_update(model, optimizer, batch, PPOConfig(advantage_scope="nope"), torch.Generator())


def test_preset_sets_its_pieces_and_names_the_variant():
    config = TrainConfig.for_task("navigation", preset="authors", seed=3)
    assert config.method_name == "goalprox+authors" and config.seed == 3
    assert config.max_steps == 100 and config.env_params(evaluation=True)["max_steps"] == 50
    assert config.proximity.agent_data == "episodes" and not config.proximity.agent_sample_replacement
    assert not config.ppo.bootstrap_truncation and config.ppo.advantage_scope == "rollout"
    assert config.ppo.learning_rate == TrainConfig().ppo.learning_rate  # untouched pieces stay
    overridden = TrainConfig.for_task("navigation", preset="authors", max_steps=50)
    assert overridden.max_steps == 50  # a flag beats the preset
    for name, value in PRESETS["authors"].items():  # every piece names a field of TrainConfig or of its section
        assert name in TrainConfig.__dataclass_fields__
        if name in SECTIONS:
            assert set(value) <= set(SECTIONS[name].__dataclass_fields__)
    with pytest.raises(ValueError, match="not 'maze2d'"):
        TrainConfig.for_task("maze2d", preset="authors")
    with pytest.raises(ValueError, match="unknown preset"):
        TrainConfig.for_task("navigation", preset="nope")


def test_learning_rate_follows_the_5m_schedule_by_default():
    assert TrainConfig().lr_schedule_steps == 5_000_000
    assert TrainConfig.for_task("navigation", fast=True).lr_schedule_steps == 5_000_000


@pytest.mark.parametrize("lr_schedule_steps, horizon", [(2 * 8 * 16, 2 * 8 * 16), (0, 4 * 8 * 16)])
def test_each_update_runs_at_the_scheduled_learning_rate(monkeypatch, lr_schedule_steps, horizon):
    """Linear decay from ppo.learning_rate to 0 over lr_schedule_steps (0: over total_steps), set
    before each update: 4 updates of 8 envs x 16 steps over a horizon of 2 updates run at
    1, 1/2, 0, 0 of the initial rate; over total_steps at 1, 3/4, 1/2, 1/4."""
    import goalprox_tutorial.training as training

    rates = []
    original = training.algorithm1_iteration

    def recording(learner):
        rates.append(learner.optimizer.param_groups[0]["lr"])
        return original(learner)

    monkeypatch.setattr(training, "algorithm1_iteration", recording)
    config = tiny(total_steps=4 * 8 * 16, eval_interval=4, lr_schedule_steps=lr_schedule_steps)
    train(config, progress=False)
    steps_per_update, lr0 = config.num_envs * config.num_steps, config.ppo.learning_rate
    expected = [lr0 * max(1 - (u - 1) * steps_per_update / horizon, 0) for u in range(1, 5)]
    assert rates == pytest.approx(expected, rel=1e-12, abs=0)
    assert rates[0] == lr0 and rates[-1] == (0 if lr_schedule_steps else lr0 / 4)


def test_train_goal_completion_is_the_last_100_training_episodes(monkeypatch):
    # record every rollout's episodes and recompute the window independently
    import goalprox_tutorial.training as training

    seen = []
    original = training.collect_rollout

    def recording(*args, **kwargs):
        rollout, obs = original(*args, **kwargs)
        seen.append(rollout.terminated[rollout.dones].tolist())
        return rollout, obs

    monkeypatch.setattr(training, "collect_rollout", recording)
    result = train(tiny(max_steps=3, total_steps=5 * 8 * 16), progress=False)
    window = collections.deque(maxlen=100)
    for outcomes, row in zip(seen, result.metrics[1:]):
        window.extend(outcomes)
        assert row["train_goal_completion"] == pytest.approx(np.mean(window))
    assert sum(map(len, seen)) > 100  # the window did roll


@pytest.mark.parametrize(
    "piece",
    [
        {"proximity": {"agent_data": "episodes"}},
        {"proximity": {"agent_sample_replacement": False}},
        {"reward_update_first": True},
        {"proximity": {"uncertainty_unbiased": True}},
        {"proximity": {"head": "code"}},
    ],
)
def test_each_piece_changes_the_run(piece):
    base = train(tiny(), progress=False).metrics
    changed = train(tiny(**piece), progress=False).metrics
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    assert strip(changed) != strip(base)


def test_when_the_state_statistics_take_in_the_rollout(monkeypatch):
    # with policy.obs_stats_update="after_update" the statistics change only after the update, so the
    # first PPO epoch starts at probability ratio 1 and with the stored values
    import goalprox_tutorial.training as training

    gaps = []
    original = training.ppo_update

    def checking(model, optimizer, batch, config, generator):
        with torch.no_grad():
            log_probs, _, values = model.evaluate(batch["states"], batch["actions"])
        log_prob_gap = (log_probs - batch["log_probs"]).abs().max().item()
        gaps.append((log_prob_gap, (values - batch["values"]).abs().max().item()))
        return original(model, optimizer, batch, config, generator)

    monkeypatch.setattr(training, "ppo_update", checking)

    def maze2d(**overrides):
        return TrainConfig.for_task(
            "maze2d",
            total_steps=2 * 8 * 16,
            num_envs=8,
            num_steps=16,
            eval_interval=2,
            eval_episodes=4,
            torch_threads=1,
            proximity={"pretrain_epochs": 1, "online_samples": 64},
            **overrides,
        )

    result = train(maze2d(policy={"obs_stats_update": "after_update"}), progress=False)
    assert len(gaps) == 2 and max(max(g) for g in gaps) < 1e-4, gaps
    assert abs(result.metrics[-1]["losses/first_minibatch_kl"]) < 1e-5
    assert result.metrics[-1]["losses/explained_variance"] <= 1.0
    # the MuJoCo tasks' default: the statistics take in the rollout first, so the first epoch starts off 1
    # by their shift, which PPO's clip then bounds
    assert TrainConfig.for_task("maze2d").policy.obs_stats_update == "before_update"
    # the same order wherever normalisation is turned on, also on a task that does not normalise
    assert TrainConfig.for_task("navigation", policy={"normalize_obs": True}).policy.obs_stats_update == "before_update"
    gaps.clear()
    train(maze2d(), progress=False)
    assert len(gaps) == 2 and max(g[0] for g in gaps) > 1e-3, gaps


def test_rollout_values_are_the_critics():
    import gymnasium as gym

    from goalprox_tutorial.tasks import make_env
    from goalprox_tutorial.training import collect_rollout

    env = make_env("navigation", num_envs=4, max_steps=5)
    obs, _ = env.reset(seed=0)
    torch.manual_seed(0)
    model = ActorCritic((19, 19, 4), gym.spaces.Discrete(4), encoder="strided")
    rollout, _ = collect_rollout(env, model, obs, 12, with_values=True)
    assert len(rollout.final_states) > 0  # some episodes ended inside the rollout
    with torch.no_grad():
        from goalprox_tutorial.training import evaluate_states

        now, following = evaluate_states(model.value, rollout)
        torch.testing.assert_close(rollout.values, now, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(rollout.next_values(model.value), following, rtol=1e-5, atol=1e-6)


def _flat(config: TrainConfig) -> dict:
    """Every setting of ``config`` by its dotted name (``"proximity.lr"``)."""
    flat = {}
    for name, value in config.to_dict().items():
        if isinstance(value, dict):
            flat.update({f"{name}.{key}": item for key, item in value.items()})
        else:
            flat[name] = value
    return flat


@pytest.mark.parametrize(
    "preset, section, field, value",
    [
        ("no-online", "proximity", "online_update", False),
        ("no-uncertainty", "proximity", "uncertainty_coef", 0.0),
        ("linear", "proximity", "label_kind", "linear"),
        ("no-pretrain", "proximity", "pretrain_epochs", 0),
        ("ranking", "proximity", "loss", "ranking"),
        ("action-input", "proximity", "action_input", True),
        ("spectral-norm", "discriminator", "spectral_norm", True),
        ("delta0.8", "proximity", "delta", 0.8),
        ("delta0.9", "proximity", "delta", 0.9),
        ("delta0.95", "proximity", "delta", 0.95),
        ("delta0.99", "proximity", "delta", 0.99),
    ],
)
def test_an_ablation_preset_changes_its_one_setting(preset, section, field, value):
    for task in ("navigation", "fetch_push"):
        base, variant = TrainConfig.for_task(task), TrainConfig.for_task(task, preset=preset)
        changed = {k for k, v in _flat(base).items() if _flat(variant)[k] != v}
        # a task whose default already has the value (NAVIGATION's delta 0.8, FETCH's 0.95) changes only the name
        same = getattr(getattr(base, section), field) == value
        assert changed == ({"variant"} if same else {f"{section}.{field}", "variant"}) and variant.variant == preset
        assert getattr(getattr(variant, section), field) == value


def test_the_standardized_presets_change_d_and_nothing_else():
    for task in ("navigation", "fetch_push"):
        base = _flat(TrainConfig.for_task(task))
        for preset, fields in [
            ("spectral-norm-standardized", {"discriminator.spectral_norm", "discriminator.inputs"}),
            ("standardized-inputs", {"discriminator.inputs"}),
        ]:
            variant = _flat(TrainConfig.for_task(task, preset=preset))
            assert {k for k, v in base.items() if variant[k] != v} == {*fields, "variant"}
            assert variant["discriminator.inputs"] == "expert"
            assert variant["discriminator.spectral_norm"] is (preset == "spectral-norm-standardized")


def test_the_raw_input_presets_change_d_s_inputs_on_the_vector_tasks_and_nothing_else():
    for task in ("maze2d", "fetch_push", "ant_reach"):
        base = _flat(TrainConfig.for_task(task))
        assert base["discriminator.inputs"] == "policy"
        for preset, fields in [
            ("raw-inputs", {"discriminator.inputs"}),
            ("spectral-norm-raw-inputs", {"discriminator.inputs", "discriminator.spectral_norm"}),
        ]:
            variant = _flat(TrainConfig.for_task(task, preset=preset))
            assert {k for k, v in base.items() if variant[k] != v} == {*fields, "variant"}
            assert variant["discriminator.inputs"] == "raw"
    base = _flat(TrainConfig.for_task("ant_reach"))
    variant = _flat(TrainConfig.for_task("ant_reach", preset="marker-noise-raw-inputs"))
    assert {k for k, v in base.items() if variant[k] != v} == {"marker_noise", "discriminator.inputs", "variant"}


def test_no_online_update_keeps_the_offline_function():
    result = train(tiny(proximity={"online_update": False}), progress=False)
    pretrained = train(tiny(total_steps=8 * 16, proximity={"online_update": False}), progress=False)
    for a, b in zip(result.reward_source.ensemble.parameters(), pretrained.reward_source.ensemble.parameters()):
        assert torch.equal(a, b)  # 3 updates or 1: the same pretrained weights
    assert "proximity/loss" not in result.metrics[-1]


def test_no_pretraining_starts_from_the_initial_function():
    result = train(tiny(proximity={"pretrain_epochs": 0}), progress=False)
    assert "proximity/pretrain_loss" not in result.metrics[0] and "proximity/loss" in result.metrics[-1]


def test_the_ranking_variant_trains_on_eq6_and_ranks_later_states_higher(navigation_demos_25):
    config = tiny(proximity={"pretrain_epochs": 2, "loss": "ranking"})
    source = make_reward_source(config, navigation_demos_25, torch.Generator().manual_seed(0))
    first = int(navigation_demos_25.lengths[0])
    assert first not in source.pair_starts.tolist() and first - 1 in source.pair_starts.tolist()  # within one demo
    logs = source.pretrain()
    with torch.no_grad():
        f = source.ensemble(source.expert_states[: first + 1]).mean(0)  # the first demonstration, s_0 .. s_T
    assert logs["proximity/pretrain_loss"] < 5 * np.log(2)  # below chance (5 members x log 2)
    assert f[-1] > f[0]  # the goal state ranks above the start
    result = train(config, progress=False)
    assert "proximity/loss" in result.metrics[-1]


def test_the_action_input_variant_scores_states_with_the_action_taken(navigation_demos_25):
    from goalprox_tutorial.tasks import make_env

    config = tiny(proximity={"action_input": True})
    source = make_reward_source(config, navigation_demos_25, torch.Generator().manual_seed(0))
    first = int(navigation_demos_25.lengths[0])
    assert source.expert_states.shape[1:] == (19, 19, 8)
    planes = source.expert_states[: first + 1, 0, 0, 4:]  # the action part at one cell
    assert planes[:first].sum(-1).eq(1).all() and planes[first].sum() == 0  # one-hot actions; none after s_T
    assert planes[:first].argmax(-1).tolist() == np.asarray(navigation_demos_25.actions[0]).tolist()
    env = make_env("navigation", num_envs=4, max_steps=5)
    obs, _ = env.reset(seed=0)
    import gymnasium as gym

    from goalprox_tutorial.rollouts import collect_rollout

    rollout, _ = collect_rollout(env, ActorCritic((19, 19, 4), gym.spaces.Discrete(4), encoder="strided"), obs, 12)
    now, following = source._inputs(rollout)
    assert now.shape == following.shape == (12, 4, 19, 19, 8)
    ended = rollout.dones
    assert following[ended][..., 4:].sum() == 0 and following[-1][..., 4:].sum() == 0  # no next action known
    t, n = torch.nonzero(~ended[:-1])[0]
    assert following[t, n, 0, 0, 4:].argmax() == rollout.actions[t + 1, n]  # the action taken next
    rewards, _ = source.rewards(rollout)
    assert rewards.shape == (12, 4)
    base = train(tiny(), progress=False).metrics
    changed = train(config, progress=False).metrics
    assert changed[-1]["proximity/loss"] != base[-1]["proximity/loss"]
    with pytest.raises(ValueError, match=re.escape("proximity.action_input needs proximity.agent_data='acted'")):
        tiny(proximity={"action_input": True, "agent_data": "episodes"}).validate()


def test_the_action_input_variant_runs_on_a_vector_task():
    config = TrainConfig.for_task(
        "maze2d",
        preset="action-input",
        total_steps=8 * 16,
        num_envs=8,
        num_steps=16,
        eval_episodes=4,
        torch_threads=1,
        proximity={"pretrain_epochs": 1, "online_samples": 64},
    )
    result = train(config, progress=False)
    assert result.reward_source.expert_states.shape[1] == 6 + 2 and "proximity/loss" in result.metrics[-1]


def test_without_bootstrapping_a_time_out_ends_the_return_as_a_goal_does(monkeypatch):
    # the same tiny run twice, short episodes so time-outs fall inside the rollouts
    import goalprox_tutorial.training as training

    seen = {}
    original = training.compute_gae

    def recording(rewards, values, next_values, no_bootstrap, dones, gamma, lam):
        seen.setdefault("masks", []).append(no_bootstrap.clone())
        seen.setdefault("dones", []).append(dones.clone())
        return original(rewards, values, next_values, no_bootstrap, dones, gamma, lam)

    monkeypatch.setattr(training, "compute_gae", recording)
    train(tiny(max_steps=5), progress=False)
    bootstrapped = seen.pop("masks")
    assert any((d & ~m).any() for m, d in zip(bootstrapped, seen["dones"]))  # time-outs are not terminal
    seen.clear()
    train(tiny(max_steps=5, ppo={"bootstrap_truncation": False}), progress=False)
    assert all(torch.equal(m, d) for m, d in zip(seen["masks"], seen["dones"]))  # every end is terminal


@pytest.mark.parametrize("preset", ["linear", "delta0.95", "delta0.99"])
def test_a_label_preset_trains_on_its_labels(navigation_demos_25, preset):
    from goalprox_tutorial.proximity import proximity_labels

    config = TrainConfig.for_task("navigation", preset=preset)
    source = make_reward_source(config, navigation_demos_25, torch.Generator().manual_seed(0))
    length = int(navigation_demos_25.lengths[0])
    kind = "linear" if preset == "linear" else "exp"
    expected = proximity_labels(length, config.proximity.delta, kind, horizon=config.max_steps)
    np.testing.assert_allclose(source.expert_labels[: length + 1].numpy(), expected, rtol=1e-6)
    default = make_reward_source(TrainConfig.for_task("navigation"), navigation_demos_25, torch.Generator())
    assert not torch.allclose(source.expert_labels, default.expert_labels)


def test_the_no_uncertainty_preset_rewards_the_change_of_the_mean_only(navigation_demos_25):
    from goalprox_tutorial.proximity import proximity_rewards

    config = TrainConfig.for_task("navigation", preset="no-uncertainty")
    source = make_reward_source(config, navigation_demos_25, torch.Generator().manual_seed(0))
    env = make_env("navigation", num_envs=4)
    rollout, _ = collect_rollout(env, ActorCritic((19, 19, 4), env.single_action_space), env.reset(seed=2)[0], 6)
    rewards, _ = source.rewards(rollout)
    with torch.no_grad():
        now, nxt = (ensemble_stats(source.ensemble(x.flatten(0, 1))) for x in (rollout.states, rollout.next_states()))
    changes = (nxt.mean.clamp(0, 1) - now.mean.clamp(0, 1)).reshape(rewards.shape)
    torch.testing.assert_close(rewards, changes)  # no -lambda U term
    assert nxt.std.abs().sum() > 0  # the ensemble does disagree: the default would subtract it
    with_penalty = proximity_rewards(now.mean, nxt.mean, nxt.std, 0.01).reshape(rewards.shape)
    assert not torch.allclose(rewards, with_penalty)


def test_the_step_penalty_subtracts_its_constant_from_every_reward(navigation_demos_25):
    env = make_env("navigation", num_envs=4)
    rollout, _ = collect_rollout(env, ActorCritic((19, 19, 4), env.single_action_space), env.reset(seed=2)[0], 6)
    source = make_reward_source(TrainConfig.for_task("navigation"), navigation_demos_25, torch.Generator())
    rewards = {}
    for penalty in (0.0, 0.25):  # the same ensemble, with and without the penalty
        source.config = dataclasses.replace(source.config, step_penalty=penalty)
        rewards[penalty], _ = source.rewards(rollout)
    torch.testing.assert_close(rewards[0.25], rewards[0.0] - 0.25)
    assert rewards[0.0].std() > 0  # Eq. 5 itself varies: the constant is all that differs
