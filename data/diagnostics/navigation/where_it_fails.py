"""Where trained NAVIGATION policies fail: success on the fixed evaluation episodes split by
whether the start and the goal lie in the demonstrations' 25% coverage cells, and by the
shortest-path distance from start to goal; and how well the run's final proximity function
follows the ideal 0.95^d for covered and held-out goals (correlation over every agent cell of 40
layouts, the fraction of moves one step closer to the goal that get a positive Eq. 5 reward, and
the mean clipped f at the goal-reached state s_T, the agent on its goal).

    python data/diagnostics/navigation/where_it_fails.py RUN_DIR [RUN_DIR ...] [--episodes 1000]

Same episodes (seeds) as ``evaluation.goal_completion``, 50-step episodes, stochastic policy.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from goalprox_tutorial.evaluation import eval_seeds
from goalprox_tutorial.experts import shortest_distances
from goalprox_tutorial.proximity import ProximityEnsemble, ensemble_stats
from goalprox_tutorial.tasks import make_env
from goalprox_tutorial.tasks import navigation as nav
from goalprox_tutorial.training import load_trained


@torch.no_grad()
def episodes(model, episodes: int, seed: int, deterministic: bool = False) -> dict[str, np.ndarray]:
    env = make_env("navigation", num_envs=episodes, max_steps=50, coverage=1.0)
    obs, _ = env.reset(seed=eval_seeds(episodes).tolist())
    start, goal, walls = env.agent.copy(), env.goal.copy(), env.walls.copy()
    distance = shortest_distances(walls, goal)[np.arange(episodes), start[:, 0], start[:, 1]]
    finished, succeeded = np.zeros(episodes, bool), np.zeros(episodes, bool)
    torch.manual_seed(seed)
    while not finished.all():
        actions, _ = model.act(torch.as_tensor(obs), deterministic=deterministic)
        obs, _, terminated, truncated, info = env.step(actions.numpy())
        succeeded |= info["success"] & ~finished
        finished |= terminated | truncated
    covered = nav.ROOM_CELLS[nav.coverage_cells(0.25)]
    inside = lambda cells: (cells[:, None, :] == covered[None]).all(-1).any(-1)  # noqa: E731
    return {"success": succeeded, "start_in": inside(start), "goal_in": inside(goal), "distance": distance}


@torch.no_grad()
def proximity_quality(
    ensemble: ProximityEnsemble, goal_cells: np.ndarray, layouts: int = 40
) -> tuple[float, float, float]:
    """Correlation of the final ensemble mean with 0.95^d, P(clipped f rises | one step closer) and
    the mean clipped f at the goal-reached state."""
    predicted, ideal, rises, at_goal = [], [], [], []
    rng = np.random.default_rng(1)
    for layout in range(layouts):
        doors, _, _ = nav.sample_layouts(np.array([layout]), np.array([7]), np.arange(nav.NUM_ROOM_CELLS))
        walls = nav.walls_from_doors(doors)[0]
        goal = goal_cells[rng.integers(len(goal_cells))]
        grid_states, cells = nav.states_for_every_agent_cell(walls, goal)
        f = ensemble_stats(ensemble(torch.as_tensor(grid_states))).mean.clamp(0, 1).numpy()
        d = shortest_distances(walls[None], goal[None])[0][cells[:, 0], cells[:, 1]]
        predicted.append(f)
        ideal.append(0.95**d)
        at_goal.append(f[d == 0].mean())
        value = {tuple(c): (fi, di) for c, fi, di in zip(cells, f, d)}
        for (r, c), (fi, di) in value.items():  # every move to a neighbour one step closer
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                nxt = value.get((r + dr, c + dc))
                if nxt is not None and nxt[1] == di - 1:
                    rises.append(nxt[0] > fi)
    correlation = np.corrcoef(np.concatenate(predicted), np.concatenate(ideal))[0, 1]
    return float(correlation), float(np.mean(rises)), float(np.mean(at_goal))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        "| run | all | start and goal covered | goal covered, start not | goal held out | "
        "distance <= 10 | 11-20 | > 20 | f vs 0.95^d: corr. covered / held out | P(f rises when closer) "
        "covered / held out | f at s_T covered / held out |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for run in args.runs:
        result = load_trained(run)
        e = episodes(result.model, args.episodes, result.config.seed)
        s, d = e["success"], e["distance"]
        groups = [
            np.ones_like(s),
            e["start_in"] & e["goal_in"],
            ~e["start_in"] & e["goal_in"],
            ~e["goal_in"],
            d <= 10,
            (d > 10) & (d <= 20),
            d > 20,
        ]
        covered = nav.ROOM_CELLS[nav.coverage_cells(0.25)]
        held_out = np.array([c for c in nav.ROOM_CELLS if not (covered == c).all(1).any()])
        quality = [proximity_quality(result.reward_source.ensemble, cells) for cells in (covered, held_out)]
        print(
            f"| `{run}` | "
            + " | ".join(f"{s[g].mean():.3f} (n={g.sum()})" for g in groups)
            + f" | {quality[0][0]:.2f} / {quality[1][0]:.2f} | {quality[0][1]:.2f} / {quality[1][1]:.2f}"
            + f" | {quality[0][2]:.2f} / {quality[1][2]:.2f} |"
        )


if __name__ == "__main__":
    main()
