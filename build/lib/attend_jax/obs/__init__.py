"""Observations: robot-centred local maps, their exact distance transform, and the LDM / LM / LID / OI
observation kinds."""
