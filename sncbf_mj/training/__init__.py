"""Training: rollouts and the dynamics fit, barrier data, losses, two-phase SN-CBF training."""
