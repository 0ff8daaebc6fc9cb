"""The paper's baselines (Section 4, appendix F.3), as fair as the method: same demonstration
files, budget, policy network and evaluation, and none of the baseline bugs of the authors'
public code (clvrai/goal_prox_il; listed in notebook 03b).

- ``discriminators``  GAIfO-s D(s'), GAIfO D(s, s'), GAIL D(s, a): reward sources for
  ``training.train``, so they run with goal proximity's PPO, reward normalisation and evaluation;
- ``bc``              behavioural cloning, 80/20 split by trajectory, early stopping;
- ``bco``             BCO(alpha): an inverse dynamics model from the agent's own play, then BC;
- ``sqil``            SQIL: soft Q-learning with expert reward 1 and agent reward 0;
- ``goalgail``        GoalGAIL and DDPG + HER (their goals, replay and networks: ``her``);
- ``common``          expert transitions, the one-output-per-action network, run files.

GAIfO-s, GAIfO and BCO learn from observation (they never see the expert's actions); GAIL, BC and
SQIL learn from demonstration. BC, BCO and SQIL do not use PPO: ``training.train`` hands them to their trainers
(``methods.train_without_ppo``).
"""
