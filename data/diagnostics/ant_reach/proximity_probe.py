"""What a finished ANT REACH goalprox run's proximity function says along episodes: does it rise as
the torso nears the goal, on the agent's episodes and on the expert's, and which inputs move it?

    python data/diagnostics/ant_reach/proximity_probe.py RUN    # RUN: a finished goalprox run

Plays the run's policy (stochastic, as in training) and the expert (``data/experts/ant_reach``,
deterministic) on the 200 evaluation episodes at the run's noise, and the expert at noise 0, and
scores every state of steps 0-49 with the run's trained ensemble (mean over members, clipped to
[0, 1], as in the reward) and with a fresh offline pretraining of the same settings (Eq. 1 only,
the function before any online update). Printed for each: success, the mean proximity at steps 0,
10, 20, 30, 40, the rank correlation of proximity with minus the distance to the goal over all
states, and the mean proximity of states nearer than 1 m and farther than 3 m. Then, on the
agent's states, how the trained proximity moves when the goal - torso input is set to 0 (as if at
the goal) and when the goal marker's height and orientation are set to their noiseless values
(the initial-joint noise also perturbs the marker's free joint, which the demonstrations never show).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from goalprox_tutorial import evaluation, training
from goalprox_tutorial.runs import load_training_demos
from goalprox_tutorial.tasks import ant, make_env

EPISODES = evaluation.DEFAULT_EVAL_EPISODES
MARKER_POSE = slice(ant.STATE_LAYOUT.index("goal_marker_z"), ant.STATE_LAYOUT.index("goal_marker_qz") + 1)
GOAL_MINUS_TORSO = slice(len(ant.STATE_LAYOUT) - 2, len(ant.STATE_LAYOUT))


def play(model: torch.nn.Module, params: dict, deterministic: bool) -> tuple[float, np.ndarray, np.ndarray]:
    """Success, states (50, EPISODES, 132) of steps 0-49 and distances (50, EPISODES) to the goal."""
    states, distances = [], []

    def observe(env: ant.AntReachVecEnv, obs: np.ndarray, running: np.ndarray) -> None:
        if running.all():  # steps 1-49 (at step 50 the copies show their next episode)
            states.append(obs.copy())
            distances.append(np.linalg.norm(env.goal - env.torso_xy, axis=1))

    env = make_env("ant_reach", num_envs=EPISODES, **params)  # step 0: the start states
    obs, _ = env.reset(seed=evaluation.eval_seeds(EPISODES).tolist())
    states.append(obs.copy())
    distances.append(np.linalg.norm(env.goal - env.torso_xy, axis=1))
    success = evaluation.goal_completion(model, "ant_reach", params, EPISODES, deterministic, observe=observe)
    return success, np.stack(states), np.stack(distances)


@torch.no_grad()
def proximity(ensemble: torch.nn.Module, states: np.ndarray) -> np.ndarray:
    """Clipped ensemble mean of states (..., 132): (...)."""
    flat = torch.as_tensor(states.reshape(-1, states.shape[-1]))
    return ensemble(flat).float().mean(0).clamp(0, 1).numpy().reshape(states.shape[:-1])


def rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = np.argsort(np.argsort(a.ravel())), np.argsort(np.argsort(b.ravel()))
    return float(np.corrcoef(ra, rb)[0, 1])


def report(name: str, success: float, f: np.ndarray, distance: np.ndarray) -> None:
    near, far = f[distance < 1.0], f[distance > 3.0]
    print(
        f"  {name:<34} success {success:.3f} | f at steps 0/10/20/30/40: "
        + " ".join(f"{v:.3f}" for v in f.mean(1)[::10])
        + f" | rank corr(f, -d) {rank_correlation(f, -distance):+.2f}"
        + f" | f(d < 1 m) {near.mean() if near.size else float('nan'):.3f} ({near.size}), f(d > 3 m) {far.mean():.3f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    run = parser.parse_args().run
    torch.set_num_threads(1)
    result = training.load_trained(run)
    config = result.config
    trained = result.reward_source.ensemble.eval()
    torch.manual_seed(config.seed)  # the offline ensemble's initialisation
    offline_source = training.make_reward_source(
        config, load_training_demos(config), torch.Generator().manual_seed(config.seed)
    )
    offline_source.pretrain()
    offline = offline_source.ensemble.eval()
    expert = training.load_trained("data/experts/ant_reach").model
    noisy = config.env_params(evaluation=True)
    clean = {**noisy, "noise": 0.0}
    print(f"run {run} (noise {noisy['noise']}); proximity: trained (end of run) / offline (Eq. 1 only)")
    plays = {
        "agent (stochastic), run's noise": play(result.model, noisy, False),
        "expert (deterministic), run's noise": play(expert, noisy, True),
        "expert (deterministic), noise 0": play(expert, clean, True),
    }
    for label, ensemble in (("trained", trained), ("offline", offline)):
        print(label)
        for name, (success, states, distance) in plays.items():
            report(name, success, proximity(ensemble, states), distance)
    _, states, distance = plays["agent (stochastic), run's noise"]
    base = proximity(trained, states)
    at_goal = states.copy()
    at_goal[..., GOAL_MINUS_TORSO] = 0.0
    denoised = states.copy()
    denoised[..., MARKER_POSE] = ant.GOAL_INIT_QPOS[2:].astype(np.float32)
    print("agent's states, trained proximity (mean):")
    print(f"  as played {base.mean():.3f}; goal - torso set to 0 {proximity(trained, at_goal).mean():.3f}; ", end="")
    print(f"marker pose noiseless {proximity(trained, denoised).mean():.3f}")
    marker_spread = np.abs(states[..., MARKER_POSE] - ant.GOAL_INIT_QPOS[2:]).mean()
    expert_spread = np.abs(
        plays["expert (deterministic), noise 0"][1][..., MARKER_POSE] - ant.GOAL_INIT_QPOS[2:]
    ).mean()
    print(
        f"  marker pose, mean |offset| from the noiseless start: agent {marker_spread:.4f}, "
        f"expert at 0 {expert_spread:.4f}"
    )


if __name__ == "__main__":
    main()
