"""Train a stable-baselines3 agent on the native vector environment.

    python -m training.train training/configs/sac.toml [--out runs/sac] [--timesteps N] [--resume]
    spherical-gym train sac            # same, by config name

A run directory holds: ``config.toml`` (the resolved config), ``checkpoints/`` (model +
VecNormalize statistics every ``checkpoint_every`` steps), ``best_model.zip`` with
``best_model_vecnormalize.pkl`` and ``best_model.json`` (the model with the best validation score,
selected on the validation split only — never on leaderboard suites), ``final_model.zip``,
``validation.csv`` (the learning curve) and ``tb/`` (tensorboard logs).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CONFIG_DIR = Path(__file__).resolve().parent / "configs"

__all__ = ["TrainConfig", "load_config", "main", "train", "train_from_cli"]


@dataclass
class TrainConfig:
    """A training recipe (one TOML file in training/configs)."""

    name: str
    algo: str
    total_timesteps: int
    seed: int = 0
    num_envs: int = 8
    env: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    validation_suite: str = "validation-disturbed-v1"
    eval_every: int = 50_000
    checkpoint_every: int = 100_000
    norm_reward: bool = True
    #: Decisions every `action_repeat` control steps (zero-order hold), see spherical_gym.wrappers.
    action_repeat: int = 1

    @property
    def env_options(self) -> dict[str, Any]:
        """Options an evaluation must give the environment (the action mode of residual agents)."""
        keys = ("action_mode", "residual_controller", "residual_scale")
        return {k: self.env[k] for k in keys if k in self.env}


def load_config(path_or_name: str) -> TrainConfig:
    """Reads a TOML recipe by path or by its name in training/configs.

    Raises:
        ValueError: missing file, invalid TOML, unknown or missing keys.
    """
    path = Path(path_or_name)
    if not path.exists():
        path = CONFIG_DIR / f"{path_or_name}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.toml")))
        raise ValueError(f"training config {path_or_name!r} not found; known configs: {known}")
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
    if cfg.algo.lower() not in ("ppo", "sac", "td3", "tqc"):
        raise ValueError(f"{path}: algo must be one of ppo, sac, td3, tqc; got {cfg.algo!r}")
    return cfg


def _algorithm(name: str) -> type:
    import stable_baselines3 as sb3

    if name == "tqc":
        from sb3_contrib import TQC

        return TQC
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[name]


def make_training_env(cfg: TrainConfig, seed: int) -> Any:
    """SphericalVecEnv → (VecActionRepeat) → VecMonitor → VecNormalize for the recipe."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv
    from spherical_gym.wrappers import VecActionRepeat

    venv = SphericalVecEnv(num_envs=cfg.num_envs, seed=seed, **cfg.env)
    if cfg.action_repeat > 1:
        venv = VecActionRepeat(venv, cfg.action_repeat)
    venv = VecMonitor(venv)
    return VecNormalize(
        venv, norm_obs=True, norm_reward=cfg.norm_reward, gamma=cfg.hyperparams.get("gamma", 0.99)
    )


class _SnapshotPolicy:
    """Evaluation adapter: the current model with a frozen copy of the normalization statistics."""

    def __init__(self, model: Any, vecnormalize: Any, env_options: dict[str, Any]) -> None:
        self.model = model
        self.obs_rms = vecnormalize.obs_rms.copy()
        self.clip, self.eps = vecnormalize.clip_obs, vecnormalize.epsilon
        self.id, self.label, self.env_options = "training-snapshot", "snapshot", env_options
        self._state = None
        self._hold: Any = None

    def describe(self) -> dict[str, Any]:
        return {"kind": "snapshot"}

    def act(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        if self._hold is not None:
            return self._hold(obs, episode_start)
        return self._predict(obs, episode_start)

    def _predict(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        norm = np.clip(
            (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps), -self.clip, self.clip
        )
        actions, self._state = self.model.predict(
            norm.astype(np.float32), state=self._state, episode_start=episode_start, deterministic=True
        )
        return np.asarray(actions, dtype=np.float32)


def validation_score(model: Any, vecnormalize: Any, cfg: TrainConfig) -> tuple[float, float]:
    """(score, mean rmse °) of the model on the recipe's validation suite."""
    from spherical_gym.evaluation.report import aggregate
    from spherical_gym.evaluation.runner import evaluate_policy
    from spherical_gym.evaluation.suites import get_suite

    suite = get_suite(cfg.validation_suite)
    from spherical_gym.wrappers import ActionHold

    policy = _SnapshotPolicy(model, vecnormalize, cfg.env_options)
    if cfg.action_repeat > 1:
        policy._hold = ActionHold(policy._predict, cfg.action_repeat)
    rows = evaluate_policy(policy, suite)  # type: ignore[arg-type]
    agg = aggregate("model", suite.name, rows)
    return agg.score, agg.rmse_deg


def _save(model: Any, venv: Any, stem: Path, cfg: TrainConfig, extra: dict[str, Any] | None = None) -> None:
    stem.parent.mkdir(parents=True, exist_ok=True)
    model.save(stem.with_suffix(".zip"))
    venv.save(str(stem.parent / f"{stem.name}_vecnormalize.pkl"))
    meta = {
        "config": cfg.name,
        "algo": cfg.algo,
        "env_options": cfg.env_options,
        "action_repeat": cfg.action_repeat,
        # Always true: the statistics are saved just above, and the evaluation refuses to run the
        # model without them (spherical_gym.evaluation.policies).
        "vecnormalize": True,
        **(extra or {}),
    }
    stem.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")


def _callback(cfg: TrainConfig, out: Path, progress: bool) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm.auto import tqdm

    class TrainingMonitor(BaseCallback):
        """Progress bar, periodic checkpoints and validation with best-model keeping."""

        def __init__(self) -> None:
            super().__init__()
            self.best = math.inf
            self.next_eval = 0
            self.next_checkpoint = cfg.checkpoint_every
            self.bar: Any = None
            self.started = time.time()

        def _on_training_start(self) -> None:
            self.bar = tqdm(
                total=cfg.total_timesteps,
                initial=self.num_timesteps,
                disable=not progress,
                unit="step",
                desc=cfg.name,
            )
            self.next_eval = self.num_timesteps
            curve = out / "validation.csv"
            if curve.exists():
                rows = list(csv.DictReader(curve.open()))
                self.best = min((float(r["score"]) for r in rows), default=math.inf)

        def _validate(self) -> None:
            venv = self.model.get_vec_normalize_env()
            score, rmse = validation_score(self.model, venv, cfg)
            new_file = not (out / "validation.csv").exists()
            with open(out / "validation.csv", "a", newline="") as fh:
                writer = csv.writer(fh)
                if new_file:
                    writer.writerow(["timesteps", "wall_s", "score", "rmse_deg"])
                writer.writerow([self.num_timesteps, round(time.time() - self.started, 1), score, rmse])
            self.logger.record("validation/score", score)
            self.logger.record("validation/rmse_deg", rmse)
            if score < self.best:
                self.best = score
                _save(
                    self.model,
                    venv,
                    out / "best_model",
                    cfg,
                    {
                        "timesteps": self.num_timesteps,
                        "validation_score": score,
                        "validation_suite": cfg.validation_suite,
                    },
                )
            if self.bar is not None:
                self.bar.set_postfix(score=f"{score:.3g}", best=f"{self.best:.3g}")

        def _on_step(self) -> bool:
            if self.bar is not None:
                self.bar.n = self.num_timesteps
                self.bar.refresh() if self.n_calls % 200 == 0 else None
            if self.num_timesteps >= self.next_eval:
                self._validate()
                self.next_eval = self.num_timesteps + cfg.eval_every
            if self.num_timesteps >= self.next_checkpoint:
                _save(
                    self.model,
                    self.model.get_vec_normalize_env(),
                    out / "checkpoints" / f"step_{self.num_timesteps}",
                    cfg,
                )
                self.next_checkpoint = self.num_timesteps + cfg.checkpoint_every
            return True

        def _on_training_end(self) -> None:
            self._validate()
            if self.bar is not None:
                self.bar.close()

    return TrainingMonitor()


def _latest_checkpoint(out: Path) -> Path | None:
    ckpts = sorted((out / "checkpoints").glob("step_*.zip"), key=lambda p: int(p.stem.split("_")[1]))
    return ckpts[-1] if ckpts else None


def train(cfg: TrainConfig, out: Path, resume: bool = False, progress: bool = True) -> Path:
    """Trains the recipe into ``out``; returns the path of the best model."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(cfg.__dict__, indent=2, default=str) + "\n")
    algo = _algorithm(cfg.algo.lower())
    venv = make_training_env(cfg, cfg.seed)
    checkpoint = _latest_checkpoint(out) if resume else None
    if checkpoint is not None:
        venv = VecNormalize.load(str(checkpoint.parent / f"{checkpoint.stem}_vecnormalize.pkl"), venv.venv)
        model = algo.load(checkpoint, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
    else:
        if resume:
            print(f"no checkpoint in {out}/checkpoints: starting fresh", file=sys.stderr)
        model = algo(
            "MlpPolicy",
            venv,
            seed=cfg.seed,
            device="cpu",
            tensorboard_log=str(out / "tb"),
            policy_kwargs=cfg.policy_kwargs or None,
            verbose=0,
            **cfg.hyperparams,
        )
    remaining = max(0, cfg.total_timesteps - model.num_timesteps)
    model.learn(
        remaining,
        callback=_callback(cfg, out, progress),
        reset_num_timesteps=checkpoint is None,
        tb_log_name=cfg.name,
    )
    _save(model, venv, out / "final_model", cfg, {"timesteps": model.num_timesteps})
    venv.close()
    return out / "best_model.zip"


def train_from_cli(args: argparse.Namespace) -> int:
    """``spherical-gym train`` / ``python -m training.train``."""
    cfg = load_config(args.config)
    if args.timesteps is not None:
        cfg.total_timesteps = args.timesteps
    if args.seed is not None:
        cfg.seed = args.seed
    out = args.out or Path("runs") / cfg.name
    best = train(cfg, out, resume=args.resume, progress=not args.quiet)
    print(f"best model: {best}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m training.train``."""
    parser = argparse.ArgumentParser(
        prog="python -m training.train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("config")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--timesteps", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--quiet", action="store_true")
    try:
        return train_from_cli(parser.parse_args(argv))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
