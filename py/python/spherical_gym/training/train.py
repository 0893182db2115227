"""The training loop: a stable-baselines3 agent on the native vector environment.

    spherical-gym train sac                          # a shipped recipe, by name
    spherical-gym train my_recipe.toml --out runs/mine --timesteps 200000 --resume
    python -m spherical_gym.training sac             # the same as `spherical-gym train sac`

A run directory holds: ``config.json`` (the resolved recipe), ``checkpoints/`` (model +
VecNormalize statistics every ``checkpoint_every`` steps), ``best_model.zip`` with
``best_model_vecnormalize.pkl`` and ``best_model.json`` (the model with the best validation score,
selected on the validation split only — never on leaderboard suites), ``final_model.zip``,
``validation.csv`` (the learning curve) and ``tb/`` (tensorboard logs).

stable-baselines3 and torch are imported when a run starts, not with this module.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from spherical_gym.training.config import TrainConfig, load_config
from spherical_gym.training.validation import validation_score

__all__ = ["main", "make_training_env", "train", "train_from_cli"]


def _algorithm(name: str) -> type:
    import stable_baselines3 as sb3

    if name == "tqc":
        from sb3_contrib import TQC

        return TQC
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[name]


def make_training_env(cfg: TrainConfig, seed: int) -> Any:
    """SphericalVecEnv → (VecScoreReward) → (VecActionRepeat) → VecMonitor → VecNormalize for the recipe."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from spherical_gym.sb3 import SphericalVecEnv
    from spherical_gym.wrappers import VecActionRepeat

    env = dict(cfg.env)
    if cfg.reward == "score":
        from spherical_gym.training.reward import (
            LEADERBOARD_EPISODE_STEPS,
            VecScoreReward,
            score_reward_weights,
        )

        probe = SphericalVecEnv(num_envs=1, **env)
        config = json.loads(probe.config.to_json())
        probe.close()
        limits = config["scenario"]["nominal"]["torque_limit_nm"]
        env["reward_weights"] = score_reward_weights(
            float(config["observation"]["angle_error_rad"]),
            float(max(limits) if isinstance(limits, list) else limits),
            float(config["dt_s"]),
            cfg.score_rmse_ref_deg,
            # A failure costs what a failure rate of 1 costs, 100 score points, in the reward's
            # units (K times the score, K the steps of a leaderboard episode).
            termination_penalty=100.0 * LEADERBOARD_EPISODE_STEPS,
        )
        native = SphericalVecEnv(num_envs=cfg.num_envs, seed=seed, **env)
        venv = VecScoreReward(native, cfg.score_rmse_ref_deg)
    else:
        venv = SphericalVecEnv(num_envs=cfg.num_envs, seed=seed, **env)
    if cfg.action_repeat > 1:
        venv = VecActionRepeat(venv, cfg.action_repeat)
    venv = VecMonitor(venv)
    return VecNormalize(
        venv, norm_obs=True, norm_reward=cfg.norm_reward, gamma=cfg.hyperparams.get("gamma", 0.99)
    )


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


#: ``on_validation(timesteps, score, rmse_deg, improved)``: called after each validation, once the
#: best model (``best_model.*``) is written when ``improved`` (Ray Tune sweeps report from it).
OnValidation = Callable[[int, float, float, bool], None]


def _callback(cfg: TrainConfig, out: Path, progress: bool, on_validation: OnValidation | None = None) -> Any:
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
            improved = score < self.best
            if improved:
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
            if on_validation is not None:
                on_validation(self.num_timesteps, score, rmse, improved)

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


def train(
    cfg: TrainConfig,
    out: Path,
    resume: bool = False,
    progress: bool = True,
    on_validation: OnValidation | None = None,
) -> Path:
    """Trains the recipe into ``out``; returns the path of the best model.

    ``on_validation`` (see :data:`OnValidation`) is told every validation score.
    """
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
        if cfg.imitation:
            from spherical_gym.training.imitation import pretrain

            steps = pretrain(model, venv, cfg, out, log=lambda m: print(m, file=sys.stderr))
            (out / "imitation.json").write_text(
                json.dumps({"env_steps": steps, **cfg.imitation}, indent=2) + "\n"
            )
    remaining = max(0, cfg.total_timesteps - model.num_timesteps)
    model.learn(
        remaining,
        callback=_callback(cfg, out, progress, on_validation),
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
    """Entry point of ``python -m spherical_gym.training`` (and ``python -m training.train``).

    The same as ``spherical-gym train ARGS``: the same arguments, checks, messages and exit
    statuses.
    """
    from spherical_gym.cli import main as cli_main

    return cli_main(["train", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
