"""Every exercise check passes its reference solution, fails wrong answers (the mistakes a learner
is likely to make), reports an unfinished one (None) and a crashing one without raising."""

import numpy as np
import pytest
import torch

from goalprox_tutorial import exercises


def _off_by_one_path(walls, start, goal):
    return exercises.SOLUTIONS["shortest_path_length"](walls, start, goal) + 1


def _manhattan(walls, start, goal):
    return abs(start[0] - goal[0]) + abs(start[1] - goal[1])  # ignores the walls


def _agent_cell_left_empty(walls, agent, goal):
    state = exercises.SOLUTIONS["one_hot_state"](walls, agent, goal)
    state[agent + (1,)] = 1
    return state


def _labels_from_the_end(reached, delta=0.95):
    t = np.arange(len(reached))
    return delta ** (len(reached) - 1 - t)  # counts back from the last state, not the first goal


def _gae_bootstrapping_every_end(rewards, values, next_values, terminated, dones, gamma, gae_lambda):
    never = torch.zeros_like(terminated)
    return exercises.SOLUTIONS["gae"](rewards, values, next_values, never, dones, gamma, gae_lambda)


def _gae_across_episodes(rewards, values, next_values, terminated, dones, gamma, gae_lambda):
    never = torch.zeros_like(dones)
    return exercises.SOLUTIONS["gae"](rewards, values, next_values, terminated, never, gamma, gae_lambda)


def _labels_swapped(expert_logits, agent_logits):
    return exercises.SOLUTIONS["discriminator_loss"](agent_logits, expert_logits)


def _one_mean_over_both(expert_logits, agent_logits):
    logits = torch.cat([expert_logits, agent_logits])
    labels = torch.cat([torch.ones_like(expert_logits), torch.zeros_like(agent_logits)])
    return torch.nn.functional.binary_cross_entropy_with_logits(logits, labels)


def _ranking_the_wrong_way(earlier, later):
    return exercises.SOLUTIONS["ranking_loss_within"](later, earlier)


def _ranking_averaged_over_members(earlier, later):
    return torch.nn.functional.softplus(earlier - later).mean()


WRONG = {
    "shortest_path_length": [_off_by_one_path, _manhattan],
    "one_hot_state": [_agent_cell_left_empty],
    "labels_until_first_goal": [_labels_from_the_end],
    "gae": [_gae_bootstrapping_every_end, _gae_across_episodes],
    "discriminator_loss": [_labels_swapped, _one_mean_over_both],
    "adversarial_reward": [torch.log, lambda d: -torch.log1p(-d)],  # log D alone, -log(1 - D) alone
    "ranking_loss_within": [_ranking_the_wrong_way, _ranking_averaged_over_members],
}


@pytest.mark.parametrize("name", sorted(exercises.CHECKS))
def test_a_check_passes_the_solution_and_fails_wrong_answers(name, capsys):
    check = exercises.CHECKS[name]
    assert check(exercises.SOLUTIONS[name]) is True
    assert "✓" in capsys.readouterr().out
    for wrong in WRONG[name]:
        assert check(wrong) is False, wrong
        assert "✗" in capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(exercises.CHECKS))
def test_a_check_reports_unfinished_and_crashing_answers(name, capsys):
    check = exercises.CHECKS[name]
    assert check(lambda *args: None) is False
    assert "not done yet" in capsys.readouterr().out

    def crashing(*args):
        raise IndexError("oops")

    assert check(crashing) is False
    assert "raised IndexError: oops" in capsys.readouterr().out


def test_every_solution_can_be_shown(capsys):
    for name in exercises.SOLUTIONS:
        exercises.solution(name)
        shown = capsys.readouterr().out
        assert shown.startswith(f"def {name}(") and "_" + name not in shown.splitlines()[0]
    with pytest.raises(ValueError, match="no exercise 'nope'"):
        exercises.solution("nope")
