"""Exit selection: A* on the GVD, legs, openness, every exit plan or the exact label-setting search, and the Pareto choice (paper, Sec. III-A)."""
