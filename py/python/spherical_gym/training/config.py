"""Training recipes: the TOML files that define a run, and where they are found.

A recipe names the algorithm, the budget, the environment options (``[env]``, the keywords of
:class:`~spherical_gym.sb3.SphericalVecEnv`), the hyperparameters and the validation suite. The
shipped recipes (``ppo``, ``sac``, ``td3``, ``residual_sac_aflsmc``) are package data in
:data:`RECIPE_DIR`, so ``spherical-gym train sac`` works wherever the package is installed.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "ALGORITHMS",
    "RECIPE_DIR",
    "REWARD_KINDS",
    "TrainConfig",
    "load_config",
    "recipe_names",
    "recipe_path",
]

#: The directory of the shipped recipes (inside the installed package).
RECIPE_DIR = Path(__file__).resolve().parent / "recipes"

#: Algorithms a recipe may name (``tqc`` needs sb3-contrib).
ALGORITHMS = ("ppo", "sac", "td3", "tqc")

#: Rewards a recipe may train on: the environment's weighted reward, or the leaderboard score's
#: units (:mod:`spherical_gym.training.reward`).
REWARD_KINDS = ("env", "score")

#: ``[env]`` keys that are not environment options but settings of the training VecEnv.
_VEC_ENV_KEYS = ("threads", "info_reward_terms")


@dataclass
class TrainConfig:
    """A training recipe (one TOML file; the shipped ones are in :data:`RECIPE_DIR`).

    Attributes:
        name: the run's name (default: the file's stem); the default run directory is
            ``runs/<name>``.
        algo: ``ppo``, ``sac``, ``td3`` or ``tqc``.
        total_timesteps: training budget, in decisions (environment steps of the learner).
        seed: seed of the model and of the environments' first reset.
        num_envs: environments stepped together in the native batch.
        env: keywords of :class:`~spherical_gym.sb3.SphericalVecEnv`: the options of
            :class:`~spherical_gym.options.EnvOptions` and ``threads``/``info_reward_terms``.
        hyperparams: keywords of the stable-baselines3 algorithm.
        policy_kwargs: the algorithm's ``policy_kwargs``.
        validation_suite: the suite the best model is selected on (a validation split, never a
            leaderboard suite).
        eval_every: decisions between validations.
        checkpoint_every: decisions between checkpoints.
        norm_reward: VecNormalize also normalizes the reward.
        action_repeat: decisions every ``action_repeat`` control steps (zero-order hold, see
            :class:`spherical_gym.wrappers.VecActionRepeat`).
        reward: ``"env"`` (the environment's weighted reward, ``env.reward_weights``) or
            ``"score"`` (minus the per-step share of the leaderboard score,
            :mod:`spherical_gym.training.reward`; then ``env.reward_weights`` must be absent).
        score_rmse_ref_deg: ``reward = "score"`` only: the rmse r₀ (°) the rmse term is
            linearized around, > 0.
        imitation: the ``[imitation]`` table: DAgger pre-training of a torque-mode PPO agent from a
            memoryless reference controller before reinforcement learning
            (:class:`spherical_gym.training.imitation.ImitationConfig`); empty: none.
    """

    name: str
    algo: str
    total_timesteps: int
    seed: int = 0
    num_envs: int = 8
    env: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    validation_suite: str = "validation-disturbed-v4"
    eval_every: int = 50_000
    checkpoint_every: int = 100_000
    norm_reward: bool = True
    action_repeat: int = 1
    reward: str = "env"
    score_rmse_ref_deg: float = 0.05
    imitation: dict[str, Any] = field(default_factory=dict)

    @property
    def env_options(self) -> dict[str, Any]:
        """Options an evaluation must give the environment, written to the model's sidecar and
        from there into its policy file: the action mode of residual agents and the observation
        scales (every key of ``spherical_gym.evaluation.policies.POLICY_ENV_OPTIONS`` the recipe
        sets)."""
        keys = ("action_mode", "residual_controller", "residual_scale", "observation_scales")
        return {k: self.env[k] for k in keys if k in self.env}


def recipe_names() -> list[str]:
    """Names of the shipped recipes (sorted)."""
    return sorted(p.stem for p in RECIPE_DIR.glob("*.toml"))


def recipe_path(path_or_name: str | Path) -> Path:
    """The file of a recipe given by path or by the name of a shipped recipe.

    An existing file wins; otherwise ``path_or_name`` must be the name of a shipped recipe
    (``sac`` for ``RECIPE_DIR/sac.toml``).

    Raises:
        ValueError: neither a file nor a shipped recipe's name (the message says where it looked
            and lists the shipped recipes), or a directory.
    """
    text = str(path_or_name)
    path = Path(text)
    if path.is_file():
        return path
    if path.is_dir():
        raise ValueError(f"training config {text!r} is a directory, not a recipe file")
    names = recipe_names()
    if text in names:
        return RECIPE_DIR / f"{text}.toml"
    where = "" if path.is_absolute() else f" (relative to {Path.cwd()})"
    hint = f"; did you mean the shipped recipe {path.stem!r}?" if path.stem in names else ""
    raise ValueError(
        f"training config {text!r} not found: no such file{where} and no shipped recipe of that "
        f"name in {RECIPE_DIR} (shipped: {', '.join(names) or 'none'}){hint}"
    )


def load_config(path_or_name: str | Path) -> TrainConfig:
    """Reads and validates a recipe, by path or by the name of a shipped recipe.

    The ``[env]`` table is validated as :class:`~spherical_gym.options.EnvOptions`, so a bad
    environment option fails here, before anything is trained.

    Raises:
        ValueError: not found (see :func:`recipe_path`), invalid TOML, unknown or missing keys, an
            unknown algorithm or an invalid ``[env]`` table (the message names the file).
    """
    path = recipe_path(path_or_name)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: invalid TOML: {err}") from None
    allowed = set(TrainConfig.__dataclass_fields__)
    unknown = set(raw) - allowed
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    raw.setdefault("name", path.stem)
    try:
        cfg = TrainConfig(**raw)
    except TypeError as err:
        raise ValueError(f"{path}: {err}") from None
    if not isinstance(cfg.algo, str) or cfg.algo.lower() not in ALGORITHMS:
        raise ValueError(f"{path}: algo must be one of {', '.join(ALGORITHMS)}; got {cfg.algo!r}")
    _check_env(cfg.env, path)
    _check_reward(cfg, path)
    if cfg.imitation:
        from spherical_gym.training.imitation import ImitationConfig, check_recipe

        ImitationConfig.from_table(cfg.imitation, str(path))
        try:
            check_recipe(cfg)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
    return cfg


def _check_reward(cfg: TrainConfig, path: Path) -> None:
    """Validates ``reward`` and ``score_rmse_ref_deg`` (and their combination with ``[env]``)."""
    import math

    if cfg.reward not in REWARD_KINDS:
        raise ValueError(f"{path}: unknown reward {cfg.reward!r}; allowed: {', '.join(REWARD_KINDS)}")
    ref = cfg.score_rmse_ref_deg
    if isinstance(ref, bool) or not isinstance(ref, int | float) or not (math.isfinite(ref) and ref > 0):
        raise ValueError(f"{path}: invalid score_rmse_ref_deg = {ref!r}: allowed a finite number > 0 (°)")
    if cfg.reward == "score" and "reward_weights" in cfg.env:
        raise ValueError(
            f'{path}: reward = "score" sets the environment\'s reward weights itself; '
            "remove [env.reward_weights]"
        )


def _check_env(env: Any, path: Path) -> None:
    """Validates a recipe's ``[env]`` table (environment options and VecEnv settings)."""
    from spherical_gym.options import OPTION_NAMES, EnvOptions

    if not isinstance(env, dict):
        raise ValueError(f"{path}: `env` must be a table, got {type(env).__name__}")
    unknown = sorted(set(env) - set(OPTION_NAMES) - set(_VEC_ENV_KEYS))
    if unknown:
        raise ValueError(
            f"{path}: unknown [env] keys {unknown}; allowed: {', '.join((*OPTION_NAMES, *_VEC_ENV_KEYS))}"
        )
    try:
        EnvOptions(**{k: v for k, v in env.items() if k in OPTION_NAMES})
    except (ValueError, TypeError) as err:
        raise ValueError(f"{path}: invalid [env]: {err}") from None
