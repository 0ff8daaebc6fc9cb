"""The baselines: discriminators (GAIfO-s, GAIfO, GAIL), BC, BCO, SQIL, and their CLI runs."""

import csv
import hashlib
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import DELTAS, overriding, single_cell, tiny_config
from helpers import TINY as BASE

from goalprox_tutorial.baselines.bc import behavioural_cloning, policy_network, split_by_trajectory
from goalprox_tutorial.baselines.bco import InverseDynamics, UniformPolicy, inverse_update, moved, train_bco
from goalprox_tutorial.baselines.common import TransitionBuffer, balanced_batch, expert_transitions
from goalprox_tutorial.baselines.discriminators import DiscriminatorReward, discriminator_inputs
from goalprox_tutorial.baselines.sqil import soft_bellman_targets
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.experiments import read_metrics
from goalprox_tutorial.networks import EnsembleLinear
from goalprox_tutorial.rollouts import Rollout, collect_rollout, evaluate_states
from goalprox_tutorial.runs import TrainResult, final_summary, load_checkpoint
from goalprox_tutorial.tasks import make_env
from goalprox_tutorial.training import TrainConfig, make_reward_source, train

TINY = overriding(
    BASE,
    total_steps=2 * 8 * 16,
    discriminator={"encoder": "strided"},
    bc={"max_epochs": 2},
    bco={"inverse_encoder": "strided", "pre_steps": 128},
    sqil={"buffer_size": 1000},
)
WALL, AGENT, GOAL = 0, 2, 3


def tiny(**overrides) -> TrainConfig:
    """The tiny NAVIGATION run with ``overrides`` (sections as dicts, merged over TINY's)."""
    return tiny_config(TINY, **overrides)


def discriminator(demos: Demonstrations, method: str, generator: torch.Generator, **settings) -> DiscriminatorReward:
    """The reward source of ``method`` on NAVIGATION, D's ``settings`` (default: the small encoder)."""
    config = TrainConfig.for_task("navigation", method=method, discriminator={"encoder": "strided", **settings})
    source = make_reward_source(config, demos, generator)
    assert isinstance(source, DiscriminatorReward)
    return source


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def random_rollout(num_envs: int, num_steps: int, max_steps: int = 50, seed: int = 0) -> Rollout:
    env = make_env("navigation", num_envs=num_envs, max_steps=max_steps, coverage=1.0)
    obs, _ = env.reset(seed=seed)
    torch.manual_seed(seed)
    return collect_rollout(env, UniformPolicy(gym.spaces.Discrete(4)), obs, num_steps)[0]


# --- (s, s') pairs ----------------------------------------------------------------------------


def test_next_states_are_the_true_next_states_of_the_same_env(navigation_demos_25):
    # 3 steps, 2 envs, states are numbers: env 1 ends at t=1 (final state 99), then resets to 12
    states = torch.tensor([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])[..., None]
    rollout = Rollout(
        states=states,
        actions=torch.zeros(3, 2, dtype=torch.long),
        log_probs=torch.zeros(3, 2),
        terminated=torch.tensor([[False, False], [False, True], [False, False]]),
        truncated=torch.zeros(3, 2, dtype=torch.bool),
        final_states=torch.tensor([[99.0]]),
        final_index=torch.tensor([[1, 1]]),
        last_states=torch.tensor([[3.0], [13.0]]),
        after_goal=torch.zeros(3, 2, dtype=torch.bool),
        success=torch.zeros(3, 2, dtype=torch.bool),
    )
    np.testing.assert_array_equal(rollout.next_states()[..., 0], [[1.0, 11.0], [2.0, 99.0], [3.0, 13.0]])
    np.testing.assert_array_equal(rollout.next_states()[..., 0], evaluate_states(lambda s: s[:, 0], rollout)[1])
    gaifo = discriminator(navigation_demos_25, "gaifo", torch.Generator())
    pairs = gaifo.agent_inputs(rollout)  # GAIfO's (s, s'), time-major
    np.testing.assert_array_equal(pairs, [[0, 1], [10, 11], [1, 2], [11, 99], [2, 3], [12, 13]])


def test_pairs_of_a_real_rollout_never_cross_episodes_or_envs():
    rollout = random_rollout(num_envs=8, num_steps=40, max_steps=5)  # many episode ends
    assert rollout.dones.sum() > 40
    states = rollout.states.flatten(0, 1).numpy()
    following = rollout.next_states().flatten(0, 1).numpy()
    for state, next_state, action in zip(states, following, rollout.actions.flatten().tolist()):
        # same episode: same walls (doors move between episodes) and goal
        np.testing.assert_array_equal(state[..., WALL], next_state[..., WALL])
        assert single_cell(state[..., GOAL]) == single_cell(next_state[..., GOAL])
        # and s' is what the action does to s
        row, col = single_cell(state[..., AGENT])
        target = (row + DELTAS[action][0], col + DELTAS[action][1])
        expected = (row, col) if state[target[0], target[1], WALL] else target
        assert single_cell(next_state[..., AGENT]) == expected


# --- discriminators ---------------------------------------------------------------------------


def points_rollout(points: torch.Tensor) -> Rollout:
    """A rollout of vector states ``points`` (T + 1, N, d) with no episode end."""
    steps, envs = points.shape[0] - 1, points.shape[1]
    return Rollout(
        states=points[:-1],
        actions=torch.zeros(steps, envs, dtype=torch.long),
        log_probs=torch.zeros(steps, envs),
        terminated=torch.zeros(steps, envs, dtype=torch.bool),
        truncated=torch.zeros(steps, envs, dtype=torch.bool),
        final_states=torch.zeros(0, points.shape[-1]),
        final_index=torch.zeros(0, 2, dtype=torch.long),
        last_states=points[-1],
        after_goal=torch.zeros(steps, envs, dtype=torch.bool),
        success=torch.zeros(steps, envs, dtype=torch.bool),
    )


@pytest.mark.parametrize("method", ["gaifo-s", "gaifo"])
def test_discriminator_separates_expert_from_agent_and_rewards_expert_like_states(method):
    # 2-d states: the expert stays near (1, 1), the agent near (-1, -1)
    generator = torch.Generator().manual_seed(0)
    cloud = lambda centre, *shape: centre + 0.3 * torch.randn(*shape, 2, generator=generator)  # noqa: E731
    demos = Demonstrations([cloud(1.0, 6).numpy() for _ in range(40)], None, {"task": "navigation"})
    torch.manual_seed(0)
    config = TrainConfig.for_task("navigation", method=method, discriminator={"lr": 1e-3})
    source = make_reward_source(config, demos, generator)
    for _ in range(30):
        logs = source.update(points_rollout(cloud(-1.0, 17, 8)))
    assert logs["discriminator/expert_accuracy"] > 0.95 and logs["discriminator/agent_accuracy"] > 0.95
    agent_rewards, _ = source.rewards(points_rollout(cloud(-1.0, 17, 8)))  # held out
    expert_rewards, _ = source.rewards(points_rollout(cloud(1.0, 17, 8)))
    assert (agent_rewards < 0).float().mean() > 0.95 and (expert_rewards > 0).float().mean() > 0.95
    # the reward is log D - log(1 - D): it ranks states along the way from the agent to the expert
    line = torch.linspace(-1, 1, 9)[:, None, None].expand(9, 1, 2).contiguous()
    along, _ = source.rewards(points_rollout(line))
    assert (along[1:] > along[:-1]).float().mean() > 0.8 and along[-1] > along[0] + 4
    d = torch.sigmoid(along)
    torch.testing.assert_close(along, torch.log(d) - torch.log(1 - d), atol=1e-3, rtol=1e-3)


class Untouchable(list):
    """Expert actions that fail the test as soon as anything reads them."""

    def _refuse(self, *args):
        raise AssertionError("the expert's actions were read")

    __getitem__ = __iter__ = __len__ = __array__ = _refuse


def demos_with_untouchable_actions(demos: Demonstrations) -> Demonstrations:
    return Demonstrations(demos.observations, Untouchable(), demos.metadata)


@pytest.mark.parametrize("method", ["gaifo-s", "gaifo"])
def test_learning_from_observation_discriminators_never_see_actions(navigation_demos_25, method):
    demos = demos_with_untouchable_actions(navigation_demos_25)
    source = discriminator(demos, method, torch.Generator().manual_seed(0))
    rollout = random_rollout(num_envs=4, num_steps=8)
    source.update(rollout)
    assert source.rewards(rollout)[0].shape == (8, 4)
    channels = {"gaifo-s": 4, "gaifo": 8}[method]  # s' or (s, s'): no action planes
    assert source.expert_inputs.shape[1:] == (19, 19, channels)


def test_gail_reads_the_expert_actions_as_planes(navigation_demos_25):
    with pytest.raises(AssertionError, match="actions were read"):
        discriminator(demos_with_untouchable_actions(navigation_demos_25), "gail", torch.Generator())
    source = discriminator(navigation_demos_25, "gail", torch.Generator())
    expert = expert_transitions(navigation_demos_25)
    planes = source.expert_inputs[..., 4:]  # (K, 19, 19, 4): the one-hot action in every cell
    assert (planes == planes[:, :1, :1]).all()
    np.testing.assert_array_equal(planes[:, 0, 0].argmax(-1), expert.actions)
    np.testing.assert_array_equal(source.expert_inputs[..., :4], expert.states)


def test_spectral_norm_bounds_every_discriminator_layer(navigation_demos_25):
    source = discriminator(navigation_demos_25, "gaifo-s", torch.Generator(), spectral_norm=True)
    for _ in range(30):  # one power iteration per forward pass in training mode
        source.logits(source.expert_inputs[:32])
    source.network.eval()
    layers = [m for m in source.network.modules() if isinstance(m, (torch.nn.Conv2d, EnsembleLinear))]
    assert len(layers) == 5
    for layer in layers:
        matrix = layer.weight.flatten(1) if isinstance(layer, torch.nn.Conv2d) else layer.weight[0]
        assert torch.linalg.matrix_norm(matrix.detach(), ord=2) == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("spectral_norm", [False, True])
def test_standardized_inputs_reach_the_discriminator_at_the_experts_unit_scale(spectral_norm):
    from helpers import DEMOS_ROOT

    from goalprox_tutorial.demos import load_demos

    demos = load_demos(DEMOS_ROOT / "fetch_push_noise1.0", task="fetch_push")
    seen = []
    for inputs in ("raw", "expert"):
        config = TrainConfig.for_task(
            "fetch_push",
            method="gaifo-s",
            discriminator={"spectral_norm": spectral_norm, "inputs": inputs},
        )
        source = make_reward_source(config, demos, torch.Generator().manual_seed(0))
        hook = source.network.register_forward_pre_hook(lambda _, args: seen.append(args[0].clone()))
        source.logits(source.expert_inputs)
        source.logits(source.expert_inputs + 1e3)  # far off the expert's states: clipped at 10 stds
        hook.remove()
    raw, raw_far, standardized, far = seen
    torch.testing.assert_close(raw, expert_transitions(demos).next_states)  # "raw": the states as they are
    varying = raw.std(0) > 1e-6  # two goal coordinates are constant: they stay 0
    torch.testing.assert_close(standardized.mean(0), torch.zeros(raw.shape[1]), atol=1e-3, rtol=0)
    torch.testing.assert_close(  # within 1%: the 1e-8 added to the variance shows on a 1-mm spread
        standardized.std(0, correction=0)[varying], torch.ones(int(varying.sum())), atol=1e-2, rtol=0
    )
    assert far.max() == 10.0 and raw_far.max() > 1e3


def test_discriminator_inputs_refuse_an_unknown_method():
    with pytest.raises(ValueError, match="unknown discriminator method"):
        discriminator_inputs("gan", torch.zeros(1, 2), torch.zeros(1, 2), None, 4)


# --- BC ---------------------------------------------------------------------------------------


def test_split_is_by_trajectory_and_covers_every_trajectory_once():
    train_ids, validation_ids = split_by_trajectory(250, 0.2, seed=0)
    assert len(validation_ids) == 50 and len(train_ids) == 200
    assert sorted([*train_ids, *validation_ids]) == list(range(250))
    assert not np.array_equal(split_by_trajectory(250, 0.2, seed=1)[1], validation_ids)
    with pytest.raises(ValueError):
        split_by_trajectory(1, 0.2, seed=0)


def test_bc_stops_when_validation_loss_rises_and_restores_the_best(navigation_demos_25):
    torch.manual_seed(0)
    expert = expert_transitions(navigation_demos_25)
    train_mask, validation_mask = expert.trajectory < 3, (expert.trajectory >= 3) & (expert.trajectory < 60)
    model = policy_network(TrainConfig.for_task("navigation", policy={"encoder": "strided"}))
    result = behavioural_cloning(
        model,
        expert.states[train_mask],
        expert.actions[train_mask],
        expert.states[validation_mask],
        expert.actions[validation_mask],
        lr=3e-3,
        batch_size=8,
        patience=3,
        max_epochs=100,
        generator=torch.Generator().manual_seed(0),
    )
    epochs = len(result.history) - 1
    assert epochs < 100 and epochs == result.best_epoch + 3  # 3 epochs without improvement
    losses = [row["validation_loss"] for row in result.history]
    assert result.best_validation_loss == min(losses) and losses[-1] > min(losses)
    with torch.no_grad():
        restored = -model.distribution(expert.states[validation_mask]).log_prob(expert.actions[validation_mask]).mean()
    assert restored.item() == pytest.approx(result.best_validation_loss, rel=1e-5)


# --- BCO --------------------------------------------------------------------------------------


def test_inverse_model_learns_the_moves_from_random_play():
    torch.manual_seed(0)
    env = make_env("navigation", num_envs=32, max_steps=50, coverage=1.0)
    obs, _ = env.reset(seed=0)
    model = InverseDynamics((19, 19, 4), gym.spaces.Discrete(4), "spatial")
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    generator = torch.Generator().manual_seed(0)
    for _ in range(24):
        rollout, obs = collect_rollout(env, UniformPolicy(gym.spaces.Discrete(4)), obs, 32)
        inverse_update(
            model,
            optimizer,
            rollout.states.flatten(0, 1),
            rollout.actions.flatten(),
            rollout.next_states().flatten(0, 1),
            64,
            generator,
        )
    held_out = random_rollout(num_envs=32, num_steps=32, seed=12_345)
    states, following = held_out.states.flatten(0, 1), held_out.next_states().flatten(0, 1)
    identifiable = moved(states, following)  # a move into a wall leaves s' = s: any action fits
    assert 0.6 < identifiable.float().mean() < 0.95
    inferred = model.infer(states, following)
    accuracy = (inferred == held_out.actions.flatten())[identifiable].float().mean()
    assert accuracy > 0.98


def test_bco_never_sees_the_expert_actions(navigation_demos_25, monkeypatch):
    import goalprox_tutorial.baselines.bco as bco

    monkeypatch.setattr(bco, "load_training_demos", lambda config: demos_with_untouchable_actions(navigation_demos_25))
    result = train_bco(tiny(method="bco"), progress=False)
    assert result.metrics[-1]["env_steps"] == 256


# --- SQIL -------------------------------------------------------------------------------------


def filled_buffer(reward: float, offset: int, count: int = 10) -> TransitionBuffer:
    buffer = TransitionBuffer(capacity=count, reward=reward)
    ids = torch.arange(offset, offset + count)
    buffer.add(ids[:, None].float(), ids % 4, ids[:, None].float() + 0.5, ids % 2 == 0)
    return buffer


def test_sqil_batches_are_half_expert_with_reward_1_and_half_agent_with_reward_0():
    expert, agent = filled_buffer(1.0, offset=0), filled_buffer(0.0, offset=100)
    batch = balanced_batch(expert, agent, 64, torch.Generator().manual_seed(0))
    is_expert = batch["states"][:, 0] < 100
    np.testing.assert_array_equal(is_expert, torch.arange(64) < 32)
    np.testing.assert_array_equal(batch["rewards"], is_expert.float())
    np.testing.assert_array_equal(batch["next_states"], batch["states"] + 0.5)  # rows stay together


def test_transition_buffer_keeps_the_most_recent():
    buffer = TransitionBuffer(capacity=5, reward=0.0)
    for start in (0, 4):  # 8 transitions into 5 slots: 0, 1 and 2 are gone
        ids = torch.arange(start, start + 4)
        buffer.add(ids[:, None], ids, ids[:, None] + 100, ids > 100)
    assert buffer.size == 5 and sorted(buffer.data["states"][:, 0].tolist()) == [3, 4, 5, 6, 7]
    np.testing.assert_array_equal(buffer.data["next_states"], buffer.data["states"] + 100)


def test_soft_bellman_target_bootstraps_unless_the_goal_was_reached():
    next_q = torch.tensor([[1.0, 2.0], [1.0, 2.0]])
    targets = soft_bellman_targets(next_q, torch.tensor([1.0, 0.0]), torch.tensor([False, True]), 0.9, 0.5)
    soft_value = 0.5 * np.log(np.exp(2.0) + np.exp(4.0))  # 0.5 * logsumexp(Q / 0.5)
    np.testing.assert_allclose(targets, [1.0 + 0.9 * soft_value, 0.0], rtol=1e-6)
    cold = soft_bellman_targets(next_q, torch.zeros(2), torch.zeros(2, dtype=torch.bool), 1.0, 1e-3)
    np.testing.assert_allclose(cold, [2.0, 2.0], rtol=1e-3)  # temperature -> 0: max Q


# --- runs: determinism, files, CLI ------------------------------------------------------------


@pytest.mark.parametrize("method", ["gaifo", "bc", "bco", "sqil"])
def test_same_seed_gives_the_same_metrics(method):
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]  # noqa: E731
    first = train(tiny(method=method), progress=False)
    second = train(tiny(method=method), progress=False)
    assert strip(first.metrics) == strip(second.metrics)


@pytest.mark.parametrize("method", ["goalprox", "gaifo-s", "gaifo", "gail", "bc", "bco", "sqil"])
def test_cli_train_writes_the_same_files_for_every_method(tmp_path, method):
    flags = []
    for key, value in TINY.items():  # a section's fields are --<section>-<field>
        named = {f"{key}_{field}": item for field, item in value.items()} if isinstance(value, dict) else {key: value}
        for name, item in named.items():
            flags += [f"--{name.replace('_', '-')}", str(item)]
    out = tmp_path / method
    subprocess.run(
        [
            sys.executable,
            "-m",
            "goalprox_tutorial",
            "train",
            "--method",
            method,
            "--coverage",
            "0.25",
            *flags,
            "--out",
            str(out),
            "--quiet",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"env_steps", "wall_time_s", "goal_completion", "goal_completion_deterministic"} <= set(rows[-1])
    assert int(rows[-1]["env_steps"]) == (0 if method == "bc" else 256)
    final = json.loads((out / "final.json").read_text())
    config = json.loads((out / "config.json").read_text())
    started = {key: final[key] for key in ("command", "commit", "date", "machine", "versions", "config_sha256")}
    expected = final_summary(TrainResult(None, None, read_metrics(out), TrainConfig.from_dict(config)), started)
    own = ("finished", "checkpoint_sha256")  # written by Run.finish alone
    assert {k: v for k, v in final.items() if k not in own} == {k: v for k, v in expected.items() if k not in own}
    assert final["method"] == config["method"] == method and "--method " + method in final["command"]
    assert final["checkpoint_sha256"] == hashlib.sha256((out / "checkpoint.pt").read_bytes()).hexdigest()
    checkpoint = load_checkpoint(out)  # checks that hash before torch.load
    assert {"policy", "config"} <= set(checkpoint)
