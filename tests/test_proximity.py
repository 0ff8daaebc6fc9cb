"""Goal proximity: labels, the ensemble, the losses (Eqs. 1, 2, 6) and the reward (Eq. 5)."""

import numpy as np
import pytest
import torch

from goalprox_tutorial.proximity import (
    ProximityEnsemble,
    ensemble_stats,
    expert_states_and_labels,
    offline_loss,
    online_loss,
    proximity_labels,
    proximity_rewards,
    ranking_loss,
)


def test_exponential_labels_count_back_from_the_goal():
    labels = proximity_labels(3, delta=0.5)
    np.testing.assert_allclose(labels, [0.125, 0.25, 0.5, 1.0])
    assert proximity_labels(0)[0] == 1.0


def test_linear_labels_use_the_horizon_not_delta():
    np.testing.assert_allclose(proximity_labels(3, kind="linear", horizon=4), [0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(
        proximity_labels(3, delta=0.1, kind="linear", horizon=4),
        proximity_labels(3, delta=0.9, kind="linear", horizon=4),
    )
    assert proximity_labels(10, kind="linear", horizon=4)[0] == 0.0  # floored at 0


@pytest.mark.parametrize("kwargs", [{"kind": "cosine"}, {"kind": "linear"}, {"delta": 0.0}, {"delta": 1.5}])
def test_bad_label_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        proximity_labels(5, **kwargs)


def test_expert_labels_follow_each_trajectory(navigation_demos_25):
    states, labels = expert_states_and_labels(navigation_demos_25)
    assert len(states) == len(labels) == navigation_demos_25.num_transitions + len(navigation_demos_25)
    ends = np.cumsum(navigation_demos_25.lengths + 1) - 1
    assert (labels[ends] == 1.0).all() and (labels < 1.0).sum() == navigation_demos_25.num_transitions


def test_offline_loss_is_summed_member_mse():
    predictions = torch.tensor([[1.0, 0.0], [0.5, 0.5]])  # 2 members, 2 states
    labels = torch.tensor([1.0, 1.0])
    # member 0: (0 + 1) / 2 = 0.5; member 1: (0.25 + 0.25) / 2 = 0.25
    assert offline_loss(predictions, labels).item() == pytest.approx(0.75)


def test_online_loss_pushes_agent_states_to_zero():
    expert = torch.tensor([[1.0]])
    agent = torch.tensor([[0.5, -0.5]])
    assert online_loss(expert, torch.tensor([1.0]), agent).item() == pytest.approx(0.25)
    assert online_loss(expert, torch.tensor([1.0]), torch.zeros(1, 2)).item() == 0.0


def test_ranking_loss_prefers_later_and_expert_states():
    good = ranking_loss(torch.tensor([[0.0]]), torch.tensor([[5.0]]), torch.tensor([[5.0]]), torch.tensor([[0.0]]))
    bad = ranking_loss(torch.tensor([[5.0]]), torch.tensor([[0.0]]), torch.tensor([[0.0]]), torch.tensor([[5.0]]))
    assert good.item() < 0.02 < 9.0 < bad.item()
    tie = ranking_loss(*(torch.zeros(1, 1),) * 4)
    assert tie.item() == pytest.approx(2 * np.log(2))


def test_uncertainty_is_the_members_std():
    predictions = torch.tensor([[0.0, 1.0], [2.0, 1.0], [4.0, 1.0]])
    stats = ensemble_stats(predictions)
    np.testing.assert_allclose(stats.mean, [2.0, 1.0])
    np.testing.assert_allclose(stats.std, np.std(predictions.numpy(), axis=0))


def test_reward_clips_the_mean_and_penalises_uncertainty():
    reward = proximity_rewards(torch.tensor([-0.5, 0.2]), torch.tensor([1.7, 0.5]), torch.tensor([0.0, 1.0]), 0.1)
    np.testing.assert_allclose(reward, [1.0 - 0.0, 0.5 - 0.2 - 0.1], rtol=1e-6)


def test_reward_without_clipping_uses_the_raw_means():
    now, nxt, std = torch.tensor([-0.4, 0.5]), torch.tensor([-0.1, 1.3]), torch.tensor([0.0, 0.1])
    unclipped = proximity_rewards(now, nxt, std, uncertainty_coef=0.5, clip=False)
    torch.testing.assert_close(unclipped, torch.tensor([0.3, 0.75]))
    clipped = proximity_rewards(now, nxt, std, uncertainty_coef=0.5)
    torch.testing.assert_close(clipped, torch.tensor([0.0, 0.45]))


def test_reward_telescopes_over_an_episode():
    means = torch.tensor([0.1, 0.3, 0.2, 0.9, 1.0])  # fbar along s_0 .. s_4
    rewards = proximity_rewards(means[:-1], means[1:], torch.zeros(4), 0.01)
    assert rewards.sum().item() == pytest.approx((means[-1] - means[0]).item())


def test_ensemble_members_are_evaluated_together_but_independent():
    torch.manual_seed(0)
    ensemble = ProximityEnsemble((19, 19, 4), members=5)
    states = torch.zeros(3, 19, 19, 4, dtype=torch.uint8)
    states[:, :, :, 1] = 1
    states[:, 5, 5] = torch.tensor([0, 0, 1, 0], dtype=torch.uint8)
    out = ensemble(states)
    assert out.shape == (5, 3)
    assert len(set(out[:, 0].tolist())) == 5  # differently initialised members
    # member 2's output depends on no other member's parameters
    grads = torch.autograd.grad(out[2].sum(), list(ensemble.parameters()), allow_unused=True)
    for parameter, grad in zip(ensemble.parameters(), grads):
        if grad is None or parameter.dim() == 0:
            continue
        members_axis = grad.reshape(5, -1) if parameter.shape[0] % 5 == 0 else None
        if members_axis is not None:
            nonzero = members_axis.abs().sum(dim=1) > 0
            assert nonzero.tolist() == [False, False, True, False, False]


def test_vector_ensemble_shape():
    ensemble = ProximityEnsemble((6,), members=5)
    assert ensemble(torch.randn(7, 6)).shape == (5, 7)
