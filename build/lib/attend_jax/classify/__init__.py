"""The user-state classifier: the paper's cascade (JAX and numpy twins), the temporal HMM filter, the
synthetic Table I dataset and its report."""
