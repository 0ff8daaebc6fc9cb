"""PPO pieces: GAE with truncation, the running normaliser, and PPO on a tiny task."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from goalprox_tutorial.ppo import ActorCritic, PPOConfig, RunningMeanStd, compute_gae, ppo_update


def test_gae_bootstraps_on_truncation_not_termination():
    # t=0 plain step, t=1 truncated (time limit; V(final obs) = 4), t=2 terminated (goal).
    rewards = torch.tensor([[1.0], [2.0], [3.0]])
    values = torch.tensor([[0.5], [1.0], [1.5]])
    next_values = torch.tensor([[1.0], [4.0], [9.0]])  # 9.0 must be ignored: terminated
    terminated = torch.tensor([[False], [False], [True]])
    dones = torch.tensor([[False], [True], [True]])
    advantages, returns = compute_gae(rewards, values, next_values, terminated, dones, gamma=0.9, gae_lambda=0.8)
    # by hand: d2 = 3 - 1.5; d1 = 2 + 0.9 * 4 - 1 (no flow from t=2: new episode);
    # d0 = 1 + 0.9 * 1 - 0.5, A0 = d0 + 0.9 * 0.8 * A1
    np.testing.assert_allclose(advantages.squeeze(1), [1.4 + 0.72 * 4.6, 4.6, 1.5], rtol=1e-6)
    np.testing.assert_allclose(returns.squeeze(1), [4.712 + 0.5, 5.6, 3.0], rtol=1e-6)


def test_running_mean_std_matches_numpy():
    rms = RunningMeanStd((3,), epsilon=0.0 + 1e-12)
    data = np.random.default_rng(0).normal(2.0, 3.0, size=(500, 3))
    for chunk in np.array_split(data, 7):
        rms.update(torch.as_tensor(chunk))
    np.testing.assert_allclose(rms.mean.numpy(), data.mean(0), rtol=1e-6)
    np.testing.assert_allclose(rms.var.numpy(), data.var(0), rtol=1e-6)


def test_observation_normaliser_is_saved_with_the_policy():
    model = ActorCritic((3,), gym.spaces.Discrete(2), normalize_obs=True)
    model.obs_rms.update(torch.randn(50, 3) * 5 + 1)
    clone = ActorCritic((3,), gym.spaces.Discrete(2), normalize_obs=True)
    clone.load_state_dict(model.state_dict())
    np.testing.assert_array_equal(clone.obs_rms.mean.numpy(), model.obs_rms.mean.numpy())


def test_ppo_learns_a_contextual_bandit_in_seconds():
    """Four contexts, four arms; reward 1 for the arm matching the context."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    model = ActorCritic((4,), gym.spaces.Discrete(4))
    config = PPOConfig(learning_rate=3e-3, entropy_coef=0.0)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)

    def accuracy() -> float:
        with torch.no_grad():
            return (model.act(torch.eye(4), deterministic=True)[0] == torch.arange(4)).float().mean().item()

    assert accuracy() < 1.0
    for _ in range(30):
        contexts = torch.randint(4, (256,), generator=generator)
        states = torch.eye(4)[contexts]
        with torch.no_grad():
            actions, log_probs = model.act(states)
            values = model.value(states)
        rewards = (actions == contexts).float()
        advantages = rewards - values  # one-step episodes
        batch = {
            "states": states,
            "actions": actions,
            "log_probs": log_probs,
            "advantages": advantages,
            "returns": rewards,
            "values": values,
        }
        logs = ppo_update(model, optimizer, batch, config, generator)
    assert accuracy() == 1.0
    assert set(logs) >= {"losses/policy", "losses/value", "losses/entropy", "losses/approx_kl"}


@pytest.mark.parametrize("microbatch", [64, 256])
def test_microbatches_change_speed_not_the_gradient(microbatch):
    torch.manual_seed(0)
    model = ActorCritic((5,), gym.spaces.Discrete(3))
    states = torch.randn(256, 5)
    with torch.no_grad():
        actions, log_probs = model.act(states)
    batch = {
        "states": states,
        "actions": actions,
        "log_probs": log_probs + 0.1,
        "advantages": torch.randn(256),
        "returns": torch.randn(256),
        "values": torch.zeros(256),
    }
    results = []
    for size in (microbatch, 256):
        clone = ActorCritic((5,), gym.spaces.Discrete(3))
        clone.load_state_dict(model.state_dict())
        optimizer = torch.optim.SGD(clone.parameters(), lr=0.1)
        ppo_update(clone, optimizer, batch, PPOConfig(epochs=1, minibatches=1), torch.Generator().manual_seed(1), size)
        results.append(torch.cat([p.detach().flatten() for p in clone.parameters()]))
    torch.testing.assert_close(results[0], results[1], rtol=1e-5, atol=1e-6)


def test_gaussian_policy_for_vector_states():
    model = ActorCritic((6,), gym.spaces.Box(-1.0, 1.0, (2,)))
    states = torch.randn(5, 6)
    actions, log_probs = model.act(states)
    assert actions.shape == (5, 2) and log_probs.shape == (5,)
    new_log_probs, entropy, values = model.evaluate(states, actions)
    torch.testing.assert_close(new_log_probs, log_probs)
    assert entropy.shape == values.shape == (5,)
    mean_actions, _ = model.act(states, deterministic=True)
    torch.testing.assert_close(mean_actions, model.distribution(states).mean)


@pytest.mark.parametrize("heads", ["code", "paper"])
def test_grid_policy_heads(heads):
    """Both NAVIGATION policy variants map one-hot grids to 4 actions and a value; the authors'
    variant ("code") starts from a near-uniform policy (policy head gain 0.01)."""
    torch.manual_seed(0)
    model = ActorCritic((19, 19, 4), gym.spaces.Discrete(4), heads=heads)
    states = torch.zeros(8, 19, 19, 4)
    states[..., 1] = 1.0
    states[:, 3, 3, 2] = 1.0
    states[torch.arange(8), 5, torch.arange(8) + 2, 3] = 1.0
    dist = model.distribution(states)
    assert dist.probs.shape == (8, 4) and model.value(states).shape == (8,)
    hidden_layers = [m for m in model.actor.modules() if isinstance(m, torch.nn.Linear)]
    assert len(hidden_layers) == (1 if heads == "code" else 3)
    if heads == "code":
        np.testing.assert_allclose(dist.probs.detach().numpy(), 0.25, atol=0.01)


def test_unknown_policy_heads_are_rejected():
    with pytest.raises(ValueError, match="expected one of"):
        ActorCritic((19, 19, 4), gym.spaces.Discrete(4), heads="wide")
