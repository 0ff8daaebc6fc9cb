"""BC on demonstrations whose expert breaks shortest-path ties always the same way (the lowest
action index) instead of at random: the same 250 episodes (seeds, starts, goals, doors) and path
lengths as `data/demos/navigation_cov1.0`, but an action that is a function of the state, as a
fixed-order planner (the authors' A*) would give. BC trains with the package's defaults on each
set, seeds 0-2, and is evaluated on the 200 fixed episodes (50 steps, 100% coverage).

    python data/diagnostics/navigation/bc_controls/fixed_ties.py OUT_DIR
"""

import sys
from pathlib import Path

import numpy as np
import torch
from action_ties import shortest_path_actions  # this folder's script

from goalprox_tutorial import demos, experts, training

torch.set_num_threads(1)
out = Path(sys.argv[1])


def lowest_index_ties(env, seed):
    """The BFS expert of the freshly reset batch ``env``, its ties broken by the lowest index."""
    distances = experts.shortest_distances(env.walls, env.goal)
    act = lambda obs: experts.bfs_expert_actions(distances, env.agent)  # noqa: E731
    return act, {"expert": "bfs_shortest_path_lowest_index_ties"}


fixed = demos.collect_demos("navigation", num_demos=250, seed=0, coverage=1.0, expert=lowest_index_ties)
demos.save_demos(fixed, out / "demos_fixed_ties")
random_ties = demos.load_demos(training.TrainConfig.for_task("navigation", coverage=1.0).demos_path())
assert np.array_equal(fixed.lengths, random_ties.lengths), "the same episodes have the same shortest lengths"
ties = shortest_path_actions(fixed).sum(1) > 1
print(f"{fixed.num_transitions} transitions; states with a tie: {ties.mean():.3f}")
for name, path in (("random ties (the committed demos)", None), ("fixed ties", out / "demos_fixed_ties")):
    for seed in (0, 1, 2):
        extra = {} if path is None else {"demos": str(path)}
        config = training.TrainConfig.for_task("navigation", method="bc", coverage=1.0, seed=seed, **extra)
        tag = "random" if path is None else "fixed"
        result = training.train(config, out / f"bc_{tag}_ties_seed{seed}", progress=False)
        final = result.metrics[-1]
        print(
            f"{name}, seed {seed}: goal completion {final['goal_completion']:.3f} "
            f"(deterministic {final['goal_completion_deterministic']:.3f}); best epoch {final['bc/best_epoch']:.0f} "
            f"of {final['bc/epochs']:.0f}, train loss {final['bc/train_loss']:.3f}, "
            f"validation loss {final['bc/validation_loss']:.3f}",
            flush=True,
        )
