"""Evaluation: seeded protocol cases, metrics, the vmapped protocol, trajectories, the paper's tables,
curves and plots."""
