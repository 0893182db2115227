"""The checkout's training corner: the shipped models (``models/``) and thin entry points.

The training library and the recipes are part of the installed package,
:mod:`spherical_gym.training` (recipes in ``spherical_gym/training/recipes/``); see
docs/training.md. ``python -m training.train ARGS`` is ``spherical-gym train ARGS``.
"""
