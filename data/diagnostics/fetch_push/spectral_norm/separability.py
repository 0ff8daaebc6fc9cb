"""Can GAIfO-s's discriminator separate expert from agent states on FETCH PUSH 1.75x, with and
without spectral normalisation, on raw states and on states standardised by the expert's mean and
std? D is trained offline (Adam, lr 1e-4 as in training, then 1e-3) on the committed demonstrations'
s' against the s' of a uniformly random policy (the agent early in training), 128 + 128 per step.

Run from the repository root: python data/diagnostics/fetch_push/spectral_norm/separability.py
Writes separability.json beside this file."""

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

import goalprox_tutorial as gp
from goalprox_tutorial.baselines.common import expert_transitions
from goalprox_tutorial.baselines.discriminators import discriminator_loss, spectral_normalize
from goalprox_tutorial.networks import EnsembleNetwork

torch.manual_seed(0)
torch.set_num_threads(1)
expert = expert_transitions(gp.load_demos("data/demos/fetch_push_noise1.0", task="fetch_push")).next_states
env = gp.make_env("fetch_push", num_envs=32, seed=0, noise=1.75)
obs, _ = env.reset(seed=0)
rng = np.random.default_rng(0)
agent = []
for _ in range(128):  # 4,096 random-policy states, as one rollout
    obs, *_ = env.step(rng.uniform(-1, 1, (32, *env.single_action_space.shape)).astype(np.float32))
    agent.append(torch.as_tensor(obs))
agent = torch.cat(agent)
mean, std = expert.mean(0), expert.std(0) + 1e-6

results = {
    "expert_states": len(expert),
    "agent_states": len(agent),
    "input_std": {"expert": expert.std(0).tolist(), "agent": agent.std(0).tolist()},
}
for lr, steps in ((1e-4, 3000), (1e-3, 3000)):
    for spectral in (False, True):
        for standardised in (False, True):
            net = EnsembleNetwork(tuple(expert.shape[1:]), members=1, hidden=(64, 64), activation=nn.Tanh)
            if spectral:
                spectral_normalize(net)
            opt = torch.optim.Adam(net.parameters(), lr=lr)
            scale = (lambda x: (x - mean) / std) if standardised else (lambda x: x)
            for _ in range(steps):
                e = expert[torch.randint(len(expert), (128,))]
                a = agent[torch.randint(len(agent), (128,))]
                logits = net(scale(torch.cat([e, a])))[0].float()
                loss = discriminator_loss(logits[:128], logits[128:])
                opt.zero_grad()
                loss.backward()
                opt.step()
            net.eval()
            with torch.no_grad():
                le, la = net(scale(expert))[0].float(), net(scale(agent))[0].float()
            norm = "spectral norm" if spectral else "no spectral norm"
            key = f"lr {lr:g}, {norm}, {'standardised' if standardised else 'raw'}"
            results[key] = {
                "loss": float(discriminator_loss(le, la)),
                "expert_accuracy": float((le > 0).float().mean()),
                "agent_accuracy": float((la < 0).float().mean()),
                "mean_D_agent": float(torch.sigmoid(la).mean()),
                "logit_gap": float(le.mean() - la.mean()),
            }
            print(key, {k: round(v, 3) for k, v in results[key].items()})
(Path(__file__).parent / "separability.json").write_text(json.dumps(results, indent=1) + "\n")
