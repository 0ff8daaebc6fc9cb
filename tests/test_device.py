"""``TrainConfig.device`` (``--device cpu|auto|cuda``): on a machine without CUDA "auto" is the CPU and gives
the numbers of "cpu" bit for bit, and those are the numbers of the package before it had devices (the
onefile script, which has none, gives them too); "cuda" there is an error before anything is written; a
rollout moves each step's batch of observations to the policy's device once and the rest once per rollout;
every piece of a learner lives on the run's device; checkpoints load on the CPU. The CUDA path itself runs
only where there is a GPU: no test here pretends to have one."""

import dataclasses
import json

import gymnasium as gym
import pytest
import torch
from helpers import REPO_ROOT, TINY, tiny_config
from test_onefile import assert_same_rows, onefile, package_config

from goalprox_tutorial import load_demos
from goalprox_tutorial.__main__ import main
from goalprox_tutorial.baselines.bc import policy_network
from goalprox_tutorial.baselines.bco import UniformPolicy
from goalprox_tutorial.baselines.her import DeterministicActor, Explorer
from goalprox_tutorial.demos import Demonstrations, save_demos
from goalprox_tutorial.devices import device_of, on_cpu, resolve_device
from goalprox_tutorial.experiments import config_from_json
from goalprox_tutorial.runs import load_checkpoint
from goalprox_tutorial.training import TrainConfig, collect_rollout, make_env, make_learner, train

NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="what a machine without CUDA does")
CPU = torch.device("cpu")
# a few updates of goalprox, of a discriminator baseline (GAIfO-s, and GAIL on D's policy-normalised
# inputs on MAZE2D), of an off-policy baseline (SQIL) and of BC
RUNS = {
    "goalprox": ("navigation", dict(TINY, total_steps=3 * 8 * 16, max_steps=10, seed=4)),
    "gaifo-s": (
        "navigation",
        dict(TINY, method="gaifo-s", total_steps=3 * 8 * 16, discriminator={"encoder": "strided"}),
    ),
    "gail-maze2d": (
        "maze2d",
        dict(method="gail", num_envs=8, num_steps=16, total_steps=2 * 8 * 16, eval_interval=1, eval_episodes=4),
    ),
    "sqil": ("navigation", dict(TINY, method="sqil", total_steps=8 * 24, num_steps=8, sqil={"batch_size": 16})),
    "bc": ("navigation", dict(TINY, method="bc", bc={"max_epochs": 2})),
}


def numbers(rows: list[dict]) -> list[dict]:
    """Metric rows without their wall-clock time."""
    return [{key: value for key, value in row.items() if key != "wall_time_s"} for row in rows]


@NO_CUDA
def test_auto_is_the_cpu_and_cuda_is_a_clear_error_without_cuda(tmp_path):
    assert resolve_device("auto") == resolve_device("cpu") == CPU
    with pytest.raises(ValueError, match=r"'cuda' was asked for, but torch .* finds no CUDA device.*--device cpu"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match=r"'cuda' was asked for"):
        train(tiny_config(TINY, device="cuda"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()  # refused before anything is written, not a silent CPU run
    with pytest.raises(SystemExit, match=r"error: device 'cuda' was asked for"):
        main(["train", "--device", "cuda", "--out", str(tmp_path / "cli")])
    sweep = ["sweep", "--task", "navigation", "--methods", "goalprox", "--coverages", "0.25", "--seeds", "0"]
    with pytest.raises(SystemExit, match=r"error: device 'cuda' was asked for"):  # before any run starts
        main([*sweep, "--total-steps", "256", "--out", str(tmp_path / "sweep"), "--device", "cuda"])
    assert not (tmp_path / "sweep").exists() and not (tmp_path / "cli").exists()


def test_a_device_that_is_none_of_the_three_is_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match=r"unknown device 'gpu'; expected one of \['cpu', 'auto', 'cuda'\]"):
        tiny_config(TINY, device="gpu").validate()
    with pytest.raises(ValueError, match=r"unknown device 'gpu'; expected one of \['cpu', 'auto', 'cuda'\]"):
        resolve_device("gpu")
    with pytest.raises(SystemExit, match=r"Ray tasks of a sweep ask Ray for CPUs only"):
        main(["sweep", "--task", "navigation", "--methods", "goalprox", "--coverages", "0.25", "--seeds", "0",
              "--out", str(tmp_path), "--backend", "ray", "--device", "auto"])  # fmt: skip


@NO_CUDA
@pytest.mark.parametrize("run", list(RUNS))
def test_cpu_and_auto_give_the_same_numbers_bit_for_bit(run, tmp_path):
    task, values = RUNS[run]
    cpu = train(TrainConfig.for_task(task, **values, device="cpu"), tmp_path / "cpu", progress=False)
    auto = train(TrainConfig.for_task(task, **values, device="auto"), tmp_path / "auto", progress=False)
    assert numbers(auto.metrics) == numbers(cpu.metrics)  # ==, not close: losses, rewards, goal completion
    assert any(key.startswith(("losses/", "bc/")) for key in cpu.metrics[-1])  # numbers of learning, compared
    cpu_state, auto_state = load_checkpoint(tmp_path / "cpu"), load_checkpoint(tmp_path / "auto")
    for name, tensor in cpu_state["policy"].items():
        assert torch.equal(auto_state["policy"][name], tensor), name


@NO_CUDA
def test_auto_gives_the_numbers_of_the_onefile_script_which_has_no_devices(tmp_path):
    """The script (the package's method in one file, never given a device) is the package before devices."""
    demos = load_demos(REPO_ROOT / "data" / "demos" / "navigation_cov0.25", task="navigation")
    few = save_demos(Demonstrations(demos.observations[:25], demos.actions[:25], demos.metadata), tmp_path / "d")
    script = onefile()
    settings = script.Settings(
        seed=4, demos=str(few), total_steps=2 * 8 * 16, num_envs=8, num_steps=16, max_steps=10, eval_interval=1,
        eval_episodes=8, torch_threads=1, pretrain_epochs=1, online_samples=64,
    )  # fmt: skip
    package = train(dataclasses.replace(package_config(settings), device="auto"), progress=False).metrics
    assert_same_rows(script.train(settings, log=None), package)


@pytest.mark.parametrize("steps, envs", [(4, 2), (8, 2), (4, 6)])
def test_a_rollout_moves_one_batch_per_step_and_the_rest_once(monkeypatch, steps, envs):
    """Counted on the CPU, where a move is a no-op: each step sends the batch of every env's observation
    to the policy's device once (``Tensor.to``) and brings the actions back once (``Tensor.cpu``); the
    env's ends, successes and final observations go once per rollout, whatever the steps or envs."""
    env = make_env("navigation", num_envs=envs, max_steps=3)  # episodes end inside the rollout
    obs, _ = env.reset(seed=0)
    policy = policy_network(TrainConfig.for_task("navigation", policy={"encoder": "strided"}))
    moves, copies_back = [], []
    to, cpu = torch.Tensor.to, torch.Tensor.cpu

    def counted_to(self, *args, **kwargs):
        if any(isinstance(arg, (torch.device, str)) for arg in (*args, *kwargs.values())):
            moves.append(tuple(self.shape))
        return to(self, *args, **kwargs)

    def counted_cpu(self, *args, **kwargs):
        copies_back.append(tuple(self.shape))
        return cpu(self, *args, **kwargs)

    monkeypatch.setattr(torch.Tensor, "to", counted_to)
    monkeypatch.setattr(torch.Tensor, "cpu", counted_cpu)
    rollout, _ = collect_rollout(env, policy, obs, steps, with_values=True)
    monkeypatch.undo()
    per_step = [shape for shape in moves if shape == (envs, 19, 19, 4)][:steps]
    assert len(per_step) == steps and len(moves) == steps + 7  # + dones (2), success, after_goal, finals (2), last
    assert copies_back == [(envs,)] * steps  # the actions of all envs, once a step
    assert len(rollout.final_states) > 0
    tensors = [value for value in vars(rollout).values() if isinstance(value, torch.Tensor)]
    assert len(tensors) == 11 and all(tensor.device == device_of(policy) == CPU for tensor in tensors)


def test_every_piece_of_a_learner_lives_on_the_run_s_device():
    expected = resolve_device("auto")
    for method, extra in (("goalprox", {}), ("gaifo-s", {"discriminator": {"inputs": "policy"}})):
        config = tiny_config(TINY, method=method, device="auto", policy={"normalize_obs": True}, **extra)
        learner = make_learner(config, torch.Generator().manual_seed(0))
        source = learner.reward_source
        network = source.ensemble if method == "goalprox" else source.network
        expert = source.expert_states if method == "goalprox" else source.expert_inputs
        modules = [learner.model, network, learner.normalizer.rms]
        tensors = [t for m in modules for t in (*m.parameters(), *m.buffers())]
        tensors += [expert, learner.normalizer.returns]
        assert all(tensor.device == expected for tensor in tensors)
        if method == "gaifo-s":  # D reads the policy's own statistics, on its device
            assert source.policy_stats is learner.model.obs_rms


def test_the_device_asked_for_is_in_config_json_and_the_one_used_in_final_json(tmp_path):
    train(tiny_config(TINY, device="auto", total_steps=8 * 16), tmp_path, progress=False)
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["device"] == "auto"
    assert json.loads((tmp_path / "final.json").read_text())["machine"]["device"] == str(resolve_device("auto"))
    assert all(t.device == CPU for t in load_checkpoint(tmp_path)["policy"].values())  # loads on the CPU
    del saved["device"]  # a config.json from before the setting ran on the CPU, and reads so
    assert config_from_json(saved) == tiny_config(TINY, device="cpu", total_steps=8 * 16)


def test_state_dicts_already_on_the_cpu_are_saved_as_they_are():
    state = torch.nn.Linear(2, 3).state_dict()
    assert on_cpu(state) is state and on_cpu({"policy": state, "steps": [1, 2]})["policy"] is state
    assert on_cpu((torch.ones(2), 3))[1] == 3


def test_the_policies_without_weights_of_their_own_act_where_they_say():
    """BCO's uniform explorer draws on its device and GoalGAIL's explorer acts on its actor's (shown on
    the meta device, which holds shapes only): a rollout sends the observations there."""
    meta = torch.device("meta")
    explorer = Explorer(DeterministicActor(6, 2).to(meta), random_steps=0, random_probability=0.5, noise=0.1)
    for policy in (UniformPolicy(gym.spaces.Discrete(4), meta), explorer):
        assert device_of(policy) == meta
        actions, log_probs = policy.act(torch.zeros(3, 6, device=meta))
        assert actions.device == log_probs.device == meta and len(actions) == 3
    box = UniformPolicy(gym.spaces.Box(-1.0, 1.0, (2,)))
    assert device_of(box) == CPU and box.act(torch.zeros(3, 6))[0].device == CPU
