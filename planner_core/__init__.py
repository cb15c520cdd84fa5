"""Multi-floor AGV planning: GVD exit selection and hierarchical minimum-time trajectories."""
