"""The learned ego dynamics: rollouts from MuJoCo, a frame-invariant model, training."""
