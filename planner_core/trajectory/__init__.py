"""Trajectories: the bicycle model, the per-floor OCP, warm starts, the hierarchical method, the time grid, one floor's solve and the independent verifier (paper, Sec. II, III-B)."""
