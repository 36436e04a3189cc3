"""Pictures: world renders, the paper's figures, episode rollouts and the Fig. 16 demo."""
