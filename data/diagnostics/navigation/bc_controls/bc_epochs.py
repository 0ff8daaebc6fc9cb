"""BC on NAVIGATION without early stopping: every demonstration trains (no validation split), and
the weights after epochs 5, 10, 20, 40, ... are evaluated as they are (no restore of a best epoch),
on the 200 fixed evaluation episodes (50 steps, 100% coverage).

    python data/diagnostics/navigation/bc_controls/bc_epochs.py COVERAGE LR BATCH_SIZE EPOCHS
"""

import sys

import numpy as np
import torch

from goalprox_tutorial import evaluation
from goalprox_tutorial.baselines import bc
from goalprox_tutorial.baselines.common import expert_transitions
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.runs import load_training_demos

torch.set_num_threads(1)
coverage, lr, batch_size, epochs = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
config = TrainConfig.for_task("navigation", method="bc", coverage=coverage, seed=0)
torch.manual_seed(0)
expert = expert_transitions(load_training_demos(config))
model = bc.policy_network(config)
optimizer = torch.optim.Adam(model.parameters(), lr=lr)
generator = torch.Generator().manual_seed(0)
for epoch in range(1, epochs + 1):
    order = torch.randperm(len(expert.states), generator=generator)
    losses = []
    for start in range(0, len(order), batch_size):
        idx = order[start : start + batch_size]
        loss = -bc.action_log_likelihood(model, expert.states[idx], expert.actions[idx]).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    if epoch in (5, 10) or epoch % 20 == 0:
        params = config.env_params(evaluation=True)
        stochastic = evaluation.goal_completion(model, "navigation", params)
        deterministic = evaluation.goal_completion(model, "navigation", params, deterministic=True)
        print(
            f"epoch {epoch}: train loss {np.mean(losses):.3f}, goal completion {stochastic:.3f} "
            f"(deterministic {deterministic:.3f})",
            flush=True,
        )
