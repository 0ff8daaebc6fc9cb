"""GAIfO-s, GAIfO and GAIL: adversarial imitation as reward sources for Algorithm 1's loop.

Introduced in ``notebooks/03b_baselines.ipynb``; ``python -m goalprox_tutorial train --method gaifo-s`` (or ``gaifo``,
``gail``) runs one. A discriminator D learns to tell expert transitions (label 1) from the
agent's (label 0), and the policy is rewarded by log D - log(1 - D), which is exactly the logit of
D (Finn et al. 2016, Fu et al. 2018; the reward form of the paper's appendix F.3):

- GAIfO-s (the paper's state-only GAIfO): D(s'), the state the action led to;
- GAIfO (Torabi et al. 2018, "Generative Adversarial Imitation from Observation"): D(s, s'), the
  two grids stacked on the channel axis (8 channels on NAVIGATION);
- GAIL (Ho and Ermon 2016): D(s, a), on NAVIGATION the one-hot action added as 4 constant planes,
  on vector tasks the action appended to the state. It is the only one that uses the expert's
  actions; GAIfO-s and GAIfO get ``demos.without_actions()``.

Settings, and why:

- Network: the proximity function's, ``networks.EnsembleNetwork`` with one member -- the CNN
  encoder (``DiscriminatorConfig.encoder``) + hidden 64, ReLU on grids; an MLP 64-64, tanh on
  vector states (appendix F.2).
- Adam, lr 1e-4, batch 32 (Table 3's baseline column for NAVIGATION).
- Update, once per policy update (Table 3): one pass over the rollout's agent transitions in
  minibatches of 32, each with 32 expert transitions drawn uniformly from all demonstrations;
  binary cross-entropy, the expert and agent means summed. This is the standard GAIL update; the
  authors' GAIfO only ever saw the first ~4 steps of each rollout.
- Agent (s, s') are consecutive steps of one environment with the true s' (``Rollout.next_states``:
  the final observation at an episode end), never a reset observation or another environment's
  state. Expert pairs come from inside one demonstration; demonstrations end at the goal.
- GAIfO-s scores s' rather than s: the action is then rewarded for the state it leads to, and
  reaching the goal (every demonstration's last state) is rewarded, as Eq. 5 rewards f(s').
  D is trained on the states it scores: expert s_1..s_T against the agent's s'.
- D's inputs (``discriminator.inputs``): on the vector tasks (the default "policy") every state D reads,
  the expert's and the agent's alike, is normalised as the policy normalises its own input, by the
  policy's running mean and std (``ppo.RunningMeanStd.normalize``, clipped to [-10, 10]); GAIL's
  actions stay as they are. So the authors' code ran GAIL, GAIfO and GAIfO-s (``--gail-state-norm``,
  on by default: D read their normalised environment's states; their GoalGAIL did not). D shares the
  policy's statistics object and reads them when it is called (``protocol.Protocol`` says when they
  take in a rollout): with the default order (``policy.obs_stats_update="before_update"``, the
  reward source updated after PPO) the rewards of a rollout, PPO's update on it and D's update all
  see the statistics that have taken in that rollout; with "after_update" the rewards (and PPO's
  update) see those the rollout was collected with, and D's update, after PPO, those that have taken
  it in (the next rollout's). "expert" standardises D's inputs by the expert inputs' fixed mean and
  std (clipped to [-10, 10]), "raw" leaves them as they are (NAVIGATION's 0/1 planes; its policy
  keeps no statistics).
- Spectral normalisation (Miyato et al. 2018) of every layer with ``discriminator.spectral_norm=True`` (the
  paper's Figure 10); off by default, as in its main results. It bounds how fast the logit can
  change with the input, so its effect depends on the inputs' scale: on FETCH's raw states (metres)
  D can then barely separate expert from agent.
- PPO, reward normalisation, budget and evaluation are goal proximity's (``TrainConfig``), so
  only the reward differs. So is the agent data: with ``cut_agent_at_goal`` (MAZE2D, whose
  episodes go on at the goal) D trains on agent transitions only up to the episode's first success.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.parametrizations import spectral_norm

from goalprox_tutorial.baselines.common import expert_transitions, stack_pairs
from goalprox_tutorial.config import DISCRIMINATOR_INPUTS, DiscriminatorConfig
from goalprox_tutorial.demos import Demonstrations
from goalprox_tutorial.networks import EnsembleLinear, EnsembleNetwork, in_chunks, with_actions
from goalprox_tutorial.ppo import RunningMeanStd
from goalprox_tutorial.rollouts import RewardSource, Rollout

USES_ACTIONS = {"gaifo-s": False, "gaifo": False, "gail": True}
STATES_READ = {"gaifo-s": 1, "gaifo": 2, "gail": 1}  # the states in D's input: s', (s, s'), s (then a)


def discriminator_inputs(
    method: str, states: torch.Tensor, next_states: torch.Tensor, actions: torch.Tensor | None, num_actions: int
) -> torch.Tensor:
    """What D of ``method`` reads for transitions (s, a, s'), each (B, ...): GAIfO-s s', GAIfO
    (s, s') and GAIL (s, a), stacked on the last (channel) axis."""
    if method == "gaifo-s":
        return next_states
    if method == "gaifo":
        return stack_pairs(states, next_states)
    if method == "gail":
        # one-hot planes on grids; continuous actions appended, clipped to [-1, 1] as executed
        return with_actions(
            states, actions, torch.ones(len(states), dtype=torch.bool, device=states.device), num_actions
        )
    raise ValueError(f"unknown discriminator method {method!r}; expected one of {list(USES_ACTIONS)}")


def discriminator_loss(expert_logits: torch.Tensor, agent_logits: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy, expert label 1 and agent label 0: -log D(expert) - log(1 - D(agent)),
    each averaged over its batch (B_e,), (B_a,), then summed."""
    return F.softplus(-expert_logits).mean() + F.softplus(agent_logits).mean()


def spectral_normalize(network: nn.Module) -> nn.Module:
    """Spectral normalisation of every convolution and (one-member) ensemble linear layer."""
    for layer in list(network.modules()):
        if isinstance(layer, nn.Conv2d):
            spectral_norm(layer)
        elif isinstance(layer, EnsembleLinear):
            if layer.weight.shape[0] != 1:
                raise ValueError("spectral normalisation here is for one-member networks")
            spectral_norm(layer, dim=1)  # weight (1, in, out): the norm of the (in, out) matrix
    return network


class DiscriminatorReward(RewardSource):
    """D of GAIfO-s, GAIfO or GAIL (``method``) and the reward log D - log(1 - D)."""

    RESUME_CONSTANT = ("expert_inputs",)  # from the demonstrations (resume.py)

    def __init__(
        self,
        demos: Demonstrations,
        method: str,
        config: DiscriminatorConfig,
        generator: torch.Generator,
        num_actions: int = 0,
        cut_agent_at_goal: bool = True,
        policy_stats: RunningMeanStd | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        """``num_actions``: the task's number of actions (the one-hot width of discrete actions in GAIL's D(s, a)).
        ``policy_stats``: the policy's running state statistics (``ActorCritic.obs_rms``), which
        ``config.inputs="policy"`` reads, shared, not copied; without them, a fresh policy's (mean 0,
        variance 1), which nothing updates. ``device``: of D, the expert inputs and every update (the
        rollouts' and the policy's); D is built on the CPU first, so its initial weights are a seed's on any device."""
        if method not in USES_ACTIONS:
            raise ValueError(f"unknown discriminator method {method!r}; expected one of {list(USES_ACTIONS)}")
        if config.inputs not in DISCRIMINATOR_INPUTS:
            raise ValueError(f"unknown discriminator inputs {config.inputs!r}; expected one of {DISCRIMINATOR_INPUTS}")
        self.method, self.config, self.generator = method, config, generator
        self.cut_agent_at_goal = cut_agent_at_goal
        if not USES_ACTIONS[self.method]:
            demos = demos.without_actions()  # learning from observation: the actions never enter
        expert = expert_transitions(demos)
        self.num_actions = num_actions
        self.expert_inputs = discriminator_inputs(
            self.method, expert.states, expert.next_states, expert.actions, self.num_actions
        )
        input_shape = tuple(self.expert_inputs.shape[1:])
        grid = len(input_shape) == 3
        self.network = EnsembleNetwork(
            input_shape,
            members=1,
            hidden=(64,) if grid else (64, 64),
            encoder=config.encoder,
            activation=nn.ReLU if grid else nn.Tanh,
        )
        if config.spectral_norm:
            spectral_normalize(self.network)
        self.input_stats = None  # inputs "expert": the expert inputs' mean and variance, fixed
        if config.inputs == "expert":
            self.input_stats = RunningMeanStd(input_shape, epsilon=0.0)
            self.input_stats.update(self.expert_inputs)
        self.policy_stats = None  # inputs "policy": the policy's running state statistics, shared
        if config.inputs == "policy":
            fresh = policy_stats is None
            self.policy_stats = RunningMeanStd(tuple(expert.states.shape[1:])).to(device) if fresh else policy_stats
        self.expert_inputs, self.network = self.expert_inputs.to(device), self.network.to(device)
        if self.input_stats is not None:
            self.input_stats.to(device)
        self.optimizer = torch.optim.Adam(self.network.parameters(), lr=config.lr, fused=True)

    def logits(self, inputs: torch.Tensor) -> torch.Tensor:
        """log D - log(1 - D) for discriminator inputs (B, *input), raw as ``discriminator_inputs``
        composes them: (B,). D's network reads them as ``config.inputs`` says."""
        if self.input_stats is not None:
            inputs = self.input_stats.normalize(inputs.float())  # clipped to [-10, 10]
        elif self.policy_stats is not None:
            inputs = self.normalized_as_the_policy(inputs)
        return self.network(inputs)[0].float()

    def normalized_as_the_policy(self, inputs: torch.Tensor) -> torch.Tensor:
        """``inputs`` (B, *input) with every state in them (GAIfO's s and s', GAIL's s) normalised
        as the policy normalises its input now (``ActorCritic`` with ``normalize_obs``: its running
        mean and std, clipped to [-10, 10]); GAIL's action part stays as it is. The states lie on
        the last axis one after the other (``discriminator_inputs``), so this is the policy's
        normalisation of each, then composed again."""
        inputs = inputs.float()
        width, count = self.policy_stats.mean.shape[-1], STATES_READ[self.method]
        states = inputs[..., : count * width].unflatten(-1, (count, width)).movedim(-2, 1)  # (B, count, *state)
        normalized = self.policy_stats.normalize(states).movedim(1, -2).flatten(-2)
        return torch.cat([normalized, inputs[..., count * width :]], dim=-1)

    def agent_inputs(self, rollout: Rollout) -> torch.Tensor:
        """D's inputs for every transition of ``rollout``, (T * N, *input), with the true s'."""
        return discriminator_inputs(
            self.method,
            rollout.states.flatten(0, 1),
            rollout.next_states().flatten(0, 1),
            rollout.actions.flatten(0, 1),
            self.num_actions,
        )

    def rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """log D - log(1 - D) of every transition, (T, N), in one batched sweep."""
        self.network.eval()  # spectral normalisation: no power iteration while only scoring
        logits = in_chunks(self.logits, self.agent_inputs(rollout))
        self.network.train()
        agent_prob = torch.sigmoid(logits).mean().item()
        return logits.reshape(rollout.actions.shape[:2]), {"discriminator/agent_prob": agent_prob}

    def update(self, rollout: Rollout) -> dict[str, float]:
        """One pass over the rollout's transitions, each minibatch with as many expert ones."""
        agent = self.agent_inputs(rollout)[rollout.for_reward_learning(self.cut_agent_at_goal).flatten()]
        if not len(agent):  # every copy spent the whole rollout after its goal
            return {}
        batch = self.config.batch_size
        order = torch.randperm(len(agent), generator=self.generator)
        losses, expert_correct, agent_correct = [], [], []
        for start in range(0, len(agent), batch):
            agent_batch = agent[order[start : start + batch]]
            expert_idx = torch.randint(len(self.expert_inputs), (len(agent_batch),), generator=self.generator)
            logits = self.logits(torch.cat([self.expert_inputs[expert_idx], agent_batch]))  # one forward pass
            expert_logits, agent_logits = logits[: len(expert_idx)], logits[len(expert_idx) :]
            loss = discriminator_loss(expert_logits, agent_logits)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            losses.append(loss.item())
            expert_correct.append((expert_logits > 0).float().mean().item())
            agent_correct.append((agent_logits < 0).float().mean().item())
        return {
            "discriminator/loss": float(np.mean(losses)),
            "discriminator/expert_accuracy": float(np.mean(expert_correct)),
            "discriminator/agent_accuracy": float(np.mean(agent_correct)),
        }

    def state_dict(self) -> dict[str, Any]:
        return {"discriminator": self.network.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.network.load_state_dict(state["discriminator"])
