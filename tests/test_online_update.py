"""The settings of Eq. 2's online update that the NAVIGATION study varies, and the authors'
goal-reached state: each does what its field says (``config.ProximityConfig``, ``TrainConfig``)."""

import numpy as np
import pytest
import torch
from helpers import TINY as BASE
from helpers import check_states, numbered_rollout, overriding, tiny_config

from goalprox_tutorial import make_env
from goalprox_tutorial.config import ProximityConfig, TrainConfig
from goalprox_tutorial.proximity import GoalProximityReward, proximity_labels
from goalprox_tutorial.proximity_variants import make_goal_proximity
from goalprox_tutorial.rollouts import FinishedEpisodes, Rollout
from goalprox_tutorial.runs import load_training_demos
from goalprox_tutorial.tasks import navigation
from goalprox_tutorial.training import train

TINY = overriding(BASE, total_steps=3 * 8 * 16)
AGENT, GOAL = navigation.AGENT, navigation.GOAL


def test_finished_episodes_say_which_succeeded():
    collector = FinishedEpisodes()
    # env 0 reaches its goal at t=1; env 1 times out at t=2
    rollout = numbered_rollout(
        [[False, False], [True, False], [False, True]], [[False, False], [True, False], [False, False]]
    )
    released = collector.finished(rollout, torch.ones(3, 2, dtype=torch.bool))
    assert [(s[:, 0].tolist(), ok, final) for s, ok, final in released] == [
        ([0.0, 1.0, 1001.0], True, True),
        ([100.0, 101.0, 102.0, 1102.0], False, True),
    ]


def _reward(navigation_demos_25, **fields):
    config = ProximityConfig(**{"online_samples": 8, "batch_size": 4, **fields})
    return make_goal_proximity(navigation_demos_25, config, torch.Generator().manual_seed(0), horizon=50)


def test_with_success_labels_successful_episodes_as_the_experts(navigation_demos_25):
    reward = _reward(navigation_demos_25, with_success=True, delta=0.9)
    env = make_env("navigation", num_envs=1, coverage=1.0, seed=0)
    state = torch.as_tensor(env.reset(seed=0)[0])
    success_at = [[False], [False], [True], [False]]  # an episode of 3 steps that reaches its goal
    rollout = Rollout(
        states=state.expand(4, 1, *state.shape[1:]).clone(),
        actions=torch.zeros(4, 1),
        log_probs=torch.zeros(4, 1),
        terminated=torch.tensor(success_at),
        truncated=torch.zeros(4, 1, dtype=torch.bool),
        final_states=state.clone(),
        final_index=torch.tensor([[2, 0]]),
        last_states=state.clone(),
        after_goal=torch.zeros(4, 1, dtype=torch.bool),
        success=torch.tensor(success_at),
    )
    reward._store_agent_states(rollout, torch.ones(4, 1, dtype=torch.bool))
    assert reward.successes.size == 4 and reward.agent_buffer.size == 0  # s_0 .. s_3, none labelled 0
    np.testing.assert_allclose(reward.successes.data["labels"][:4].numpy(), proximity_labels(3, 0.9))
    states, labels = reward._expert_side(8)
    from_agent = (states == state[0]).flatten(1).all(1)
    assert int(from_agent.sum()) == 4  # half of the expert side, the successes' 4 states
    assert sorted(labels[from_agent].tolist()) == pytest.approx(sorted(proximity_labels(3, 0.9).tolist()))


def test_expert_states_without_replacement_are_distinct(navigation_demos_25):
    reward = _reward(navigation_demos_25, expert_sample_replacement=False)
    states, labels = reward._expert_side(len(reward.expert_states))  # every expert state, each once
    assert torch.equal(torch.sort(labels).values, torch.sort(reward.expert_labels).values)


def test_online_lr_applies_after_pretraining_only(navigation_demos_25):
    reward = _reward(navigation_demos_25, online_lr=1e-4, pretrain_epochs=1)
    assert reward.optimizer.param_groups[0]["lr"] == 1e-3  # pretraining at lr
    reward.pretrain()
    assert reward.optimizer.param_groups[0]["lr"] == 1e-4


@pytest.mark.parametrize("fields", [{"with_success": True}, {"online_lr": 1e-4}, {"expert_sample_replacement": False}])
def test_each_online_setting_changes_the_run(fields):
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    base = train(tiny_config(TINY), progress=False).metrics
    assert strip(train(tiny_config(TINY, proximity=fields), progress=False).metrics) != strip(base)


def test_agent_over_goal_hides_the_goal_in_goal_reached_states_only():
    config = TrainConfig.for_task("navigation", agent_over_goal=True)
    env = make_env("navigation", num_envs=64, seed=0, **config.env_params(evaluation=True))
    rng = np.random.default_rng(0)
    reached = 0
    for _ in range(200):
        obs, _, terminated, _, info = env.step(rng.integers(4, size=64))
        check_states(obs)  # reset and running states keep their goal visible
        if terminated.any():
            finals = np.stack(info["final_obs"][terminated])
            assert (finals[..., GOAL].sum(axis=(1, 2)) == 0).all()
            assert (finals[..., AGENT].sum(axis=(1, 2)) == 1).all()
            reached += int(terminated.sum())
    assert reached > 0
    assert navigation.first_invalid_state(finals, np.ones(len(finals), dtype=bool)) is None
    assert "0 goal cells" in navigation.first_invalid_state(finals, np.zeros(len(finals), dtype=bool))[1]


def test_agent_over_goal_reencodes_the_demonstrations():
    plain = load_training_demos(TrainConfig.for_task("navigation"))
    drawn = load_training_demos(TrainConfig.for_task("navigation", agent_over_goal=True))
    for before, after in zip(plain.observations[:20], drawn.observations[:20]):
        np.testing.assert_array_equal(before[:-1], after[:-1])  # only the goal-reached state changes
        assert before[-1][..., GOAL].sum() == 1 and after[-1][..., GOAL].sum() == 0
    assert drawn.metadata["params"]["agent_over_goal"] is True


def test_agent_over_goal_is_for_navigation():
    with pytest.raises(ValueError, match="agent_over_goal is for NAVIGATION"):
        TrainConfig.for_task("maze2d", agent_over_goal=True).validate()


def test_a_hand_built_reward_refuses_a_config_with_variants(navigation_demos_25):
    with pytest.raises(ValueError, match="make_goal_proximity"):
        GoalProximityReward(navigation_demos_25, ProximityConfig(with_success=True), torch.Generator(), horizon=50)


def test_config_differences_count_only_the_sections_a_method_reads():
    from dataclasses import replace

    from goalprox_tutorial.experiments import config_differences

    gaifo = TrainConfig.for_task("navigation", method="gaifo-s")
    assert config_differences(gaifo, replace(gaifo, proximity=ProximityConfig(delta=0.5))) == {}
    goalprox = TrainConfig.for_task("navigation")
    assert config_differences(goalprox, replace(goalprox, proximity=ProximityConfig(delta=0.5))) == {
        "proximity.delta": (0.8, 0.5)
    }
