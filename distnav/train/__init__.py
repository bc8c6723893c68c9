"""Training: the local region model, the shared optimizer, A3C losses and the Hogwild trainer."""
