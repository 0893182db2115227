"""Runs policies over suites: reference controllers and safetensors policies in the Rust closed
loop, every other policy through the native batch with batched inference in Python. Every path
scores with the same Rust metrics."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .policies import BuiltinPolicy, Policy, SafetensorsPolicy, check_env_options
from .suites import Episode, Suite, check_runnable

__all__ = ["evaluate_group", "evaluate_policy", "order_rows", "record_trace", "suite_config"]


def suite_config(suite: Suite, scenario: str, trajectory: str) -> Any:
    """The native environment configuration of one (scenario, trajectory) group of a suite."""
    from spherical_gym.config import make_config

    return make_config(scenario=scenario, trajectory=trajectory, horizon=suite.horizon_steps, dt=suite.dt_s)


def _row(ep: Episode, metrics: dict[str, Any], termination: str | None) -> dict[str, Any]:
    row: dict[str, Any] = {"scenario": ep.scenario, "trajectory": ep.trajectory, "seed": ep.seed}
    for key, value in metrics.items():
        row[key] = bool(value) if key == "failed" else (int(value) if key == "steps" else float(value))
    row["termination"] = termination or ""
    return row


def _closed_loop_rust(
    policy: BuiltinPolicy, config: Any, episodes: list[Episode], threads: int
) -> list[dict]:
    from spherical_gym import baselines

    results = baselines.evaluate(
        policy.name, config, [e.seed for e in episodes], threads=threads, **policy.gains
    )
    return [_row(ep, r["metrics"], r.get("termination")) for ep, r in zip(episodes, results, strict=False)]


def _closed_loop_safetensors(
    policy: SafetensorsPolicy, config: Any, episodes: list[Episode], threads: int
) -> list[dict]:
    results = policy.evaluate(config, [e.seed for e in episodes], threads=threads)
    return [_row(ep, r["metrics"], r.get("termination")) for ep, r in zip(episodes, results, strict=True)]


def _closed_loop_batched(policy: Policy, config: Any, episodes: list[Episode], threads: int) -> list[dict]:
    """Steps all episodes of a group together in the native batch; the policy acts on the batch."""
    from spherical_gym.vector import SphericalVectorEnv

    n = len(episodes)
    options = check_env_options(policy.env_options, f"policy {policy.label!r}")
    venv = SphericalVectorEnv(num_envs=n, config=config, threads=threads, **options)
    try:
        obs, _ = venv.reset(seed=[e.seed for e in episodes])
        done = np.zeros(n, dtype=bool)
        episode_start = np.ones(n, dtype=bool)
        results: list[dict | None] = [None] * n
        while not done.all():
            actions = np.clip(policy.act(obs, episode_start), -1.0, 1.0).astype(np.float32)
            obs, _, terminated, truncated, info = venv.step(actions)
            ended = (terminated | truncated) & ~done
            for i in np.flatnonzero(ended):
                metrics = {
                    k: info["episode_metrics"][k][i] for k in info["episode_metrics"] if not k.startswith("_")
                }
                reason = info["termination"][i] if "termination" in info and terminated[i] else None
                results[i] = _row(episodes[i], metrics, reason)
            done |= ended
            episode_start = np.zeros(n, dtype=bool)
        return [r for r in results if r is not None]
    finally:
        venv.close()


def evaluate_policy(
    policy: Policy, suite: Suite, threads: int = 0, on_group: Callable[[int], None] | None = None
) -> list[dict[str, Any]]:
    """Per-episode metric rows of ``policy`` on every episode of ``suite``, in suite order.

    The suite's configuration is simulated as defined; the policy's ``env_options`` may only be
    those of :data:`~spherical_gym.evaluation.policies.POLICY_ENV_OPTIONS` (``ValueError``).
    A suite of another physics version is a ``ValueError`` (:func:`~.suites.check_runnable`).
    """
    check_runnable(suite)
    rows: dict[tuple[str, str, int], dict] = {}
    for (scenario, trajectory), episodes in suite.groups().items():
        group_rows = evaluate_group(policy, suite, scenario, trajectory, threads)
        for ep, row in zip(episodes, group_rows, strict=False):
            rows[(ep.scenario, ep.trajectory, ep.seed)] = row
        if on_group:
            on_group(len(episodes))
    return order_rows(suite, rows)


def evaluate_group(
    policy: Policy, suite: Suite, scenario: str, trajectory: str, threads: int = 0
) -> list[dict[str, Any]]:
    """Metric rows of ``policy`` on the episodes of one (scenario, trajectory) group of ``suite``.

    The unit of work of the leaderboard: :func:`evaluate_policy` runs every group in turn, the
    distributed leaderboard (:mod:`spherical_gym.distributed`) runs each group as one Ray task;
    both call this function, so their rows are the same bit for bit.
    """
    episodes = suite.groups()[(scenario, trajectory)]
    config = suite_config(suite, scenario, trajectory)
    if isinstance(policy, BuiltinPolicy):
        return _closed_loop_rust(policy, config, episodes, threads)
    if isinstance(policy, SafetensorsPolicy):
        return _closed_loop_safetensors(policy, config, episodes, threads)
    return _closed_loop_batched(policy, config, episodes, threads)


def order_rows(suite: Suite, rows: dict[tuple[str, str, int], dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``suite`` keyed by (scenario, trajectory, seed), in suite order."""
    return [rows[(e.scenario, e.trajectory, e.seed)] for e in suite.episodes]


def record_trace(policy: Policy, suite: Suite, episode: Episode) -> dict[str, np.ndarray]:
    """One episode's true angles ``q``, reference ``q_ref`` and applied torque ``tau`` over ``t``.

    Reference controllers and safetensors policies are traced in the Rust closed loop; other
    policies run through the single Python environment.
    """
    config = suite_config(suite, episode.scenario, episode.trajectory)
    if isinstance(policy, BuiltinPolicy | SafetensorsPolicy):
        if isinstance(policy, SafetensorsPolicy):
            _, tr = policy.evaluate_trace(config, episode.seed)
        else:
            from spherical_gym import baselines

            _, tr = baselines.evaluate_trace(policy.name, config, episode.seed, **policy.gains)
        fields = {"t": tr["t"], "q": tr["q"], "q_ref": tr["q_d"], "tau": tr["tau"]}
        return {k: np.asarray(v, dtype=np.float32) for k, v in fields.items()}

    from spherical_gym.env import SphericalActuatorEnv

    options = check_env_options(policy.env_options, f"policy {policy.label!r}")
    env = SphericalActuatorEnv(config=config, **options)
    obs, _ = env.reset(seed=episode.seed)
    rows: dict[str, list] = {"t": [], "q": [], "q_ref": [], "tau": []}
    start = np.ones(1, dtype=bool)
    while True:
        action = policy.act(obs[None, :], start)[0]
        obs, _, terminated, truncated, _ = env.step(np.clip(action, -1.0, 1.0).astype(np.float32))
        state = env.true_state()
        for key in rows:
            rows[key].append(state[key])
        start = np.zeros(1, dtype=bool)
        if terminated or truncated:
            break
    env.close()
    return {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}
