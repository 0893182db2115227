"""Training stable-baselines3 agents on the native vector environment (installed with the package).

    spherical-gym train sac                               # a shipped recipe, by name
    spherical-gym train my_recipe.toml --out runs/mine    # a recipe file of your own
    python -m spherical_gym.training.curves runs/sac --out curves.png

- :mod:`~spherical_gym.training.config`: :class:`TrainConfig`, :func:`load_config`, the shipped
  recipes (:data:`RECIPE_DIR`, :func:`recipe_names`);
- :mod:`~spherical_gym.training.train`: :func:`train` (the loop: checkpoints, validation,
  best-model keeping, resume), :func:`make_training_env`, :func:`train_from_cli`;
- :mod:`~spherical_gym.training.validation`: :func:`validation_score` (selection on a
  validation split only);
- :mod:`~spherical_gym.training.curves`: :func:`plot_curves` (learning curves);
- :mod:`~spherical_gym.training.reward`: ``VecScoreReward`` (``reward = "score"``: the reward in
  the leaderboard score's units; imports stable-baselines3);
- :mod:`~spherical_gym.training.imitation`: DAgger pre-training from a memoryless reference
  controller (a recipe's ``[imitation]`` table);
- ``VecActionRepeat`` and ``ActionHold`` (decisions at a lower rate), from
  :mod:`spherical_gym.wrappers`.

Importing this package imports neither stable-baselines3 nor torch nor matplotlib: they load
when a run starts or a figure is drawn (``VecActionRepeat`` and ``ActionHold`` load
stable-baselines3 on first access).
"""

from __future__ import annotations

from typing import Any

from spherical_gym.training.config import RECIPE_DIR, TrainConfig, load_config, recipe_names, recipe_path
from spherical_gym.training.curves import plot_curves, read_curve
from spherical_gym.training.train import make_training_env, train, train_from_cli
from spherical_gym.training.validation import validation_score

__all__ = [
    "RECIPE_DIR",
    "ActionHold",
    "TrainConfig",
    "VecActionRepeat",
    "load_config",
    "make_training_env",
    "plot_curves",
    "read_curve",
    "recipe_names",
    "recipe_path",
    "train",
    "train_from_cli",
    "validation_score",
]

_LAZY = ("ActionHold", "VecActionRepeat")


def __getattr__(name: str) -> Any:
    """``VecActionRepeat`` and ``ActionHold`` from :mod:`spherical_gym.wrappers`, on first access."""
    if name in _LAZY:
        from spherical_gym import wrappers

        return getattr(wrappers, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
