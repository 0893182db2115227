"""Training recipes for spherical-gym agents with stable-baselines3 (see docs/training.md)."""
