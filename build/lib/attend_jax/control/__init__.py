"""Non-learned attendants: the geometric (proportional) one and the predictive DWA."""
