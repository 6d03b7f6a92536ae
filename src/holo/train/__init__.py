"""Training and evaluation: the Lightning module, trainer set-up, evaluation with the paper's tables."""
