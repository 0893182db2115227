"""Imitation pre-training (DAgger) of a torque-mode agent from a reference controller.

A recipe's ``[imitation]`` table makes :func:`spherical_gym.training.train` fit the new PPO
agent's deterministic action (the Gaussian's mean) to a memoryless reference controller's action
before reinforcement learning starts, with DAgger (Ross et al., 2011): iteration i rolls the
native batch out for one horizon acting with the teacher in a share βⁱ of the environments and
the current agent in the rest, labels every visited observation with the teacher's action, adds
them to the data set and refits the agent on all of it (mean squared error on the normalized
action). The agent so learns the teacher's law on the states it visits itself, not only on the
teacher's own trajectories, where a plain behaviour-cloning fit drifts off.

What comes out is a torque-mode policy: a network of the observation, no controller inside; the
teacher is only used for the labels. The VecNormalize statistics are set from the first
iteration's observations and then held (their count is set to :data:`FROZEN_COUNT`), so that a
reinforcement-learning phase does not shift the inputs of the fitted network. Each iteration's
fit loss and closed-loop validation score go to ``imitation.csv`` in the run directory, with the
environment steps it cost.

Only memoryless teachers are accepted (no estimator, no integral, no adaptation, no rate filter:
``smc_sat``, ``smc_tanh``, ``smc``): a network of the current observation can represent their law
exactly, while a controller with internal state would act on information the observation lacks.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FROZEN_COUNT", "ImitationConfig", "pretrain"]

#: The observation count VecNormalize is left with after imitation: later updates of its running
#: statistics then move them by a negligible share (count / (count + batch)).
FROZEN_COUNT = 1e12


@dataclass(frozen=True)
class ImitationConfig:
    """The ``[imitation]`` table of a recipe.

    Attributes:
        teacher: a memoryless reference controller preset (``smc_sat``, ``smc_tanh``, ``smc``) or
            ``<preset>@{gains}`` as the policy names of the leaderboard take it.
        iterations: DAgger iterations, an integer in [1, 100].
        beta_decay: the teacher's share of the environments in iteration i is beta_decayⁱ, in [0, 1).
        epochs: passes over the data set per iteration, an integer in [1, 1000].
        batch_size: samples per gradient step, an integer >= 1.
        learning_rate: Adam's step size, in (0, 1).
        max_samples: the data set keeps the latest ``max_samples`` labelled observations.
        log_std: the Gaussian's log standard deviation after the fit (the exploration the
            reinforcement-learning phase starts with), finite.
        scenarios: scenario presets the rollouts cycle through (iteration i uses
            ``scenarios[i % len]``), so the data cover more than the recipe's scenario; empty: the
            recipe's ``[env]`` alone.
    """

    teacher: str
    iterations: int = 6
    beta_decay: float = 0.5
    epochs: int = 8
    batch_size: int = 4096
    learning_rate: float = 1e-3
    max_samples: int = 2_000_000
    log_std: float = -4.0
    scenarios: tuple[str, ...] = ()

    @classmethod
    def from_table(cls, table: Any, source: str) -> ImitationConfig:
        """The validated table (``ValueError`` naming the key and its allowed range)."""
        if not isinstance(table, dict):
            raise ValueError(f"{source}: `imitation` must be a table, got {type(table).__name__}")
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(table) - set(names))
        if unknown:
            raise ValueError(f"{source}: unknown [imitation] keys {unknown}; allowed: {', '.join(names)}")
        if "teacher" not in table:
            raise ValueError(
                f"{source}: [imitation] needs `teacher` (a memoryless controller, e.g. 'smc_sat')"
            )
        table = dict(table)
        scenarios = table.get("scenarios", [])
        if not isinstance(scenarios, list | tuple) or not all(isinstance(x, str) for x in scenarios):
            raise ValueError(
                f"{source}: imitation.scenarios must be a list of scenario names, got {scenarios!r}"
            )
        from spherical_gym.config import SCENARIO_PRESETS

        unknown_scenarios = [x for x in scenarios if x not in SCENARIO_PRESETS]
        if unknown_scenarios:
            raise ValueError(
                f"{source}: unknown imitation.scenarios {unknown_scenarios}; "
                f"valid: {', '.join(SCENARIO_PRESETS)}"
            )
        table["scenarios"] = tuple(scenarios)
        cfg = cls(**table)
        ints = {
            "iterations": (1, 100),
            "epochs": (1, 1000),
            "batch_size": (1, 10**7),
            "max_samples": (1, 10**9),
        }
        for key, (lo, hi) in ints.items():
            value = getattr(cfg, key)
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ValueError(
                    f"{source}: invalid imitation.{key} = {value!r}: allowed an integer in [{lo}, {hi}]"
                )
        reals = {"beta_decay": (0.0, 1.0, "[0, 1)"), "learning_rate": (0.0, 1.0, "(0, 1)")}
        for key, (lo, hi, text) in reals.items():
            value = getattr(cfg, key)
            ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (lo <= value < hi if key == "beta_decay" else lo < value < hi)
            if not ok:
                raise ValueError(f"{source}: invalid imitation.{key} = {value!r}: allowed a number in {text}")
        if (
            isinstance(cfg.log_std, bool)
            or not isinstance(cfg.log_std, int | float)
            or not math.isfinite(cfg.log_std)
        ):
            raise ValueError(
                f"{source}: invalid imitation.log_std = {cfg.log_std!r}: allowed a finite number"
            )
        teacher_spec(cfg.teacher, source)
        return cfg


def teacher_spec(teacher: Any, source: str) -> Any:
    """The controller description of a teacher name; refuses controllers with internal state.

    Raises:
        ValueError: not a controller name, or a controller with internal state (the message names
            the field that makes it stateful).
    """
    from spherical_gym.evaluation.policies import resolve_policy

    if not isinstance(teacher, str):
        raise ValueError(
            f"{source}: imitation.teacher must be a controller name, got {type(teacher).__name__}"
        )
    try:
        policy = resolve_policy(teacher)
    except ValueError as err:
        raise ValueError(f"{source}: invalid imitation.teacher: {err}") from None
    from spherical_gym.baselines import resolve_spec
    from spherical_gym.evaluation.policies import BuiltinPolicy

    if not isinstance(policy, BuiltinPolicy):
        raise ValueError(f"{source}: imitation.teacher {teacher!r} is not a reference controller")
    spec = resolve_spec(policy.name, **policy.gains)
    desc = json.loads(spec.to_json())
    stateful = [
        reason
        for reason, bad in (
            (f"kind {desc['kind']!r} (adaptive or integral)", desc["kind"] != "smc"),
            ("integral = true", bool(desc.get("integral"))),
            ("rate_filter_hz > 0", float(desc.get("rate_filter_hz", 0.0)) > 0.0),
            ("an estimator", desc.get("estimator", {}).get("kind", "none") != "none"),
        )
        if bad
    ]
    if stateful:
        raise ValueError(
            f"{source}: imitation.teacher {teacher!r} has internal state ({', '.join(stateful)}); allowed: "
            "a memoryless sliding-mode law (smc, smc_sat, smc_tanh, or one of them with gains)"
        )
    return spec


def _mean_action(policy: Any, obs: Any) -> Any:
    """The PPO policy's Gaussian mean for normalized observations (a torch tensor)."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def pretrain(model: Any, vecnormalize: Any, train_cfg: Any, out: Path, log: Any = print) -> int:
    """Runs DAgger on ``model`` (a new PPO agent) and sets ``vecnormalize``'s statistics.

    Returns the environment steps the rollouts took (they are not counted as the agent's
    timesteps; docs/training.md reports them separately).

    Raises:
        ValueError: the recipe is not a torque-mode PPO recipe deciding every control step.
    """
    import torch

    from spherical_gym.baselines import ControllerPolicy
    from spherical_gym.sb3 import SphericalVecEnv
    from spherical_gym.training.validation import validation_score

    cfg = ImitationConfig.from_table(train_cfg.imitation, f"recipe {train_cfg.name!r}")
    check_recipe(train_cfg)
    env = {k: v for k, v in train_cfg.env.items() if k not in ("reward_weights", "info_reward_terms")}
    venvs = [
        SphericalVecEnv(
            num_envs=train_cfg.num_envs, seed=train_cfg.seed + 7919 + 1009 * i, info_reward_terms=False, **e
        )
        for i, e in enumerate([{**env, "scenario": x} for x in cfg.scenarios] or [env])
    ]
    spec = teacher_spec(cfg.teacher, "imitation")
    teachers = [ControllerPolicy(spec, v.config) for v in venvs]
    policy = model.policy
    params = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters()]
    optim = torch.optim.Adam(params, lr=cfg.learning_rate)
    rng = np.random.default_rng(train_cfg.seed)
    n = venvs[0].num_envs
    data_obs: list[np.ndarray] = []
    data_act: list[np.ndarray] = []
    env_steps = 0
    started = time.time()
    curve = out / "imitation.csv"
    with open(curve, "w", newline="") as fh:
        csv.writer(fh).writerow(
            ["iteration", "env_steps", "samples", "beta", "fit_mse", "wall_s", "score", "rmse_deg"]
        )
    for it in range(cfg.iterations):
        beta = cfg.beta_decay**it
        venv, teacher = venvs[it % len(venvs)], teachers[it % len(venvs)]
        horizon = int(json.loads(venv.config.to_json())["horizon_steps"])
        obs = venv.reset()
        starts = np.ones(n, dtype=bool)
        use_teacher = rng.random(n) < beta
        for _ in range(horizon):
            target = teacher.act(obs, starts)
            data_obs.append(obs.copy())
            data_act.append(np.asarray(target, dtype=np.float32))
            action = target
            if not use_teacher.all():
                with torch.no_grad():
                    norm = torch.as_tensor(vecnormalize.normalize_obs(obs), dtype=torch.float32)
                    student = np.clip(_mean_action(policy, norm).numpy(), -1.0, 1.0)
                action = np.where(use_teacher[:, None], target, student).astype(np.float32)
            obs, _, dones, _ = venv.step(action)
            starts = dones
            env_steps += n
        all_obs = np.concatenate(data_obs)[-cfg.max_samples :]
        all_act = np.concatenate(data_act)[-cfg.max_samples :]
        if it == 0:
            vecnormalize.obs_rms.mean = all_obs.mean(axis=0).astype(np.float64)
            vecnormalize.obs_rms.var = all_obs.var(axis=0).astype(np.float64)
            vecnormalize.obs_rms.count = float(len(all_obs))
        x = torch.as_tensor(vecnormalize.normalize_obs(all_obs), dtype=torch.float32)
        y = torch.as_tensor(all_act)
        mse = math.nan
        for _ in range(cfg.epochs):
            order = torch.randperm(len(x))
            total = 0.0
            for start in range(0, len(x), cfg.batch_size):
                idx = order[start : start + cfg.batch_size]
                loss = torch.mean((_mean_action(policy, x[idx]) - y[idx]) ** 2)
                optim.zero_grad()
                loss.backward()
                optim.step()
                total += loss.item() * len(idx)
            mse = total / len(x)
        score, rmse = validation_score(model, vecnormalize, train_cfg)
        row = [it, env_steps, len(x), beta, mse, round(time.time() - started, 1), score, rmse]
        with open(curve, "a", newline="") as fh:
            csv.writer(fh).writerow(row)
        log(f"imitation {it}: beta {beta:.3g}, {len(x)} samples, fit mse {mse:.3g}, validation {score:.4g}")
    with torch.no_grad():
        policy.log_std.fill_(cfg.log_std)
    # Fix the statistics the network was fitted with: reinforcement learning would otherwise move
    # them with its first rollouts and shift the inputs of the fitted network (measured: validation
    # 1.214 -> 1.233 after one rollout of 256 environments).
    vecnormalize.obs_rms.count = FROZEN_COUNT
    for v in venvs:
        v.close()
    return env_steps


def check_recipe(train_cfg: Any) -> None:
    """Imitation needs a torque-mode PPO recipe deciding every control step (``ValueError``)."""
    source = f"recipe {train_cfg.name!r}"
    if train_cfg.algo.lower() != "ppo":
        raise ValueError(f"{source}: [imitation] pre-trains PPO agents only, got algo {train_cfg.algo!r}")
    if train_cfg.env.get("action_mode", "torque") != "torque":
        raise ValueError(
            f"{source}: [imitation] needs action_mode 'torque' (the teacher's action is a torque)"
        )
    if train_cfg.action_repeat != 1:
        raise ValueError(
            f"{source}: [imitation] needs action_repeat = 1 (the teacher acts every control step), "
            f"got {train_cfg.action_repeat}"
        )
