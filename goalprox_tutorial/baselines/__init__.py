"""The paper's baselines (Section 4, appendix F.3), as fair as the method: same demonstration
files, budget, policy network and evaluation, and none of the baseline bugs of the authors'
public code (clvrai/goal_prox_il; listed in notebook 03b).

- ``discriminators``  GAIfO-s D(s'), GAIfO D(s, s'), GAIL D(s, a): reward sources for
  ``training.train``, so they run with goal proximity's PPO, reward normalisation and evaluation;
- ``bc``              behavioural cloning, 80/20 split by trajectory, early stopping;
- ``bco``             BCO(alpha): an inverse dynamics model from the agent's own play, then BC;
- ``sqil``            SQIL: soft Q-learning with expert reward 1 and agent reward 0;
- ``common``          expert transitions, the one-output-per-action network, run files.

GAIfO-s, GAIfO and BCO learn from observation (they never see the expert's actions); GAIL, BC and
SQIL learn from demonstration. BC, BCO and SQIL do not use PPO: ``training.train`` hands them to
``train_without_ppo``.
"""

from __future__ import annotations

import os
from typing import Callable

from goalprox_tutorial.baselines.bc import train_bc
from goalprox_tutorial.baselines.bco import train_bco
from goalprox_tutorial.baselines.sqil import train_sqil
from goalprox_tutorial.config import TrainConfig
from goalprox_tutorial.runs import TrainResult
from goalprox_tutorial.tasks import get_task

TRAINERS = {"bc": train_bc, "bco": train_bco, "sqil": train_sqil}


def train_without_ppo(
    config: TrainConfig,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    on_evaluation: Callable[[dict[str, float]], bool | None] | None = None,
    command: str = "goalprox_tutorial.training.train(...)",
) -> TrainResult:
    """Run BC, BCO or SQIL (``config.method``) with the arguments of ``training.train``."""
    if config.method not in TRAINERS:
        raise ValueError(f"{config.method!r} is not a method with its own trainer; expected one of {list(TRAINERS)}")
    if config.method == "sqil" and not get_task(config.task).discrete:
        raise ValueError(f"sqil is implemented for discrete actions (NAVIGATION) only, not {config.task!r}")
    return TRAINERS[config.method](config, out_dir, progress, on_evaluation, command)
