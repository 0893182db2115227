"""The performance harness behind ``spherical-gym bench``: one run, side-by-side ratios.

Everything is measured in one process and one run (the memory probe in a child process), so the
numbers compare the implementations under the same conditions; what is reported are the medians
of repeated, interleaved measurements (A, B, C, A, B, C, …: a change of background load hits
every implementation alike) and the ratios between them. Every size reported is measured;
nothing is extrapolated.

Sections of the report (:func:`run_benchmarks`):

1. ``single_env``: µs per step of ``gymnasium.make("SphericalActuator-v0")`` next to
   ``gymnasium.make("Pendulum-v1")``, both with pre-generated uniform actions (resets included),
   and the layers of the spherical step (Rust, binding, Python ``step``, Gymnasium wrappers).
2. ``vector``: env-steps/s of :class:`spherical_gym.vector.SphericalVectorEnv` (threads 1 and 2),
   of Gymnasium's ``SyncVectorEnv`` over the single environment (small N only: it is slow) and
   of the two batched NumPy plants (:mod:`spherical_gym.numpy_plant`) at each N: the general
   one (``numpy``: ``einsum``/``linalg.solve``) and the closed-form one (``numpy_closed_form``:
   explicit H⁻¹, the yardstick of the targets).
3. ``kernel``: the Rust batch kernel alone (``_native.KernelBench``: N environments stepped
   in Rust with the GIL released), threads 1 and 2, same N.
4. ``sb3``: stable-baselines3 PPO training throughput with ``SphericalVecEnv`` next to
   ``DummyVecEnv`` of single environments, and the share of the time spent in ``step_wait``.
5. ``evaluation``: closed-loop episodes/s of the reference controllers in Rust
   (``spherical_gym.baselines.evaluate``, 5 s episodes), threads 1 and 2.
6. ``memory``: RSS growth of a 16384-environment batch created and stepped (child process,
   ``/proc/self/status``), and the bytes of Rust state per environment.

Plus ``numpy_check`` (both NumPy plants against ``spherical_gym.plant.simulate`` and against each
other), ``profile`` (where the time of one step goes) and ``targets`` (each performance target:
value, threshold, met or not, and where it comes from: issue 14's targets first, then the earlier
ones that still apply).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BenchSettings", "format_report", "run_benchmarks"]

ENV_ID = "SphericalActuator-v0"
SCENARIO = "uncertain"  # the scenario of ENV_ID
CONTROLLERS = ("smc", "aflsmc", "pid", "ctc")
ACTION_POOL = 16


@dataclass(frozen=True)
class BenchSettings:
    """Sizes of one run (``full()`` for the report, ``quick()`` for the smoke test)."""

    quick: bool
    repeats: int
    budget_s: float  # target duration of one timed measurement
    single_steps: int
    sizes: tuple[int, ...]
    sync_max_n: int
    threads: tuple[int, ...] = (1, 2)
    ppo_total: int = 16384
    ppo_n_steps: int = 512
    ppo_n_epochs: int = 4
    ppo_batch_size: int = 256
    ppo_repeats: int = 3
    ppo_envs: int = 16
    eval_episodes: int = 16
    # Seven interleaved repeats like the other sections: with three, one descheduled call on a
    # shared host moved the 2-thread median by half (a full run measured 2t/1t = 1.07 where
    # closed_loop_speed gave 1.83 minutes later).
    eval_repeats: int = 7
    memory_n: int = 16384
    warmup_steps: int = 400
    check_steps: int = 1000
    profile_iters: int = 20_000
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def full(cls) -> BenchSettings:
        """The sizes of the published table."""
        return cls(
            quick=False,
            repeats=7,
            budget_s=0.25,
            single_steps=20_000,
            sizes=(1, 16, 256, 1024, 4096, 16384),
            sync_max_n=1024,
        )

    @classmethod
    def quick_settings(cls) -> BenchSettings:
        """Small sizes: the whole harness in well under a minute."""
        return cls(
            quick=True,
            repeats=2,
            budget_s=0.03,
            single_steps=1500,
            sizes=(1, 16, 256),
            sync_max_n=16,
            ppo_total=1024,
            ppo_n_steps=64,
            ppo_n_epochs=1,
            ppo_batch_size=256,
            ppo_repeats=1,
            eval_episodes=2,
            eval_repeats=1,
            memory_n=2048,
            warmup_steps=20,
            check_steps=1000,
            profile_iters=2000,
        )


# ---------------------------------------------------------------------------------------------
# timing helpers


def _summary(samples: list[float]) -> dict[str, Any]:
    """Median, spread and samples of repeated measurements."""
    return {
        "median": float(statistics.median(samples)),
        "min": float(min(samples)),
        "max": float(max(samples)),
        "samples": [float(s) for s in samples],
    }


@dataclass
class _Case:
    """One implementation at one size: ``run(steps)`` performs ``steps`` batched steps of ``n``
    environments and returns the elapsed seconds."""

    name: str
    n: int
    run: Callable[[int], float]
    min_steps: int = 3
    max_steps: int = 200_000
    warmup: int = 0
    steps: int = 0
    rates: list[float] = field(default_factory=list)


def _calibrate(case: _Case, budget_s: float) -> None:
    """Runs the case's warm-up steps, then picks the step count of one measurement so that it
    lasts about ``budget_s``."""
    if case.warmup:
        case.run(case.warmup)
    steps = case.min_steps
    elapsed = case.run(steps)
    while elapsed < 0.02 and steps < case.max_steps:
        steps = min(case.max_steps, steps * 4)
        elapsed = case.run(steps)
    per_step = elapsed / steps
    case.steps = int(min(case.max_steps, max(case.min_steps, budget_s / max(per_step, 1e-9))))


#: Rounds of the compute probe of :func:`_native.parallel_capacity` (about 7 ms per thread run).
CAPACITY_ROUNDS = 5_000_000


def _probe_capacity(threads: int, probes: list[float]) -> None:
    """Appends how many cores' worth of compute the host gives ``threads`` threads right now."""
    from spherical_gym import _native

    probes.append(_native.parallel_capacity(threads, CAPACITY_ROUNDS))


def _measure_interleaved(
    cases: list[_Case], repeats: int, budget_s: float, probe_threads: int = 1
) -> list[float]:
    """Calibrates every case, then measures them round-robin ``repeats`` times (env-steps/s).
    With ``probe_threads`` > 1, probes the host's parallel capacity before every round and after
    the last; returns the probes (empty otherwise)."""
    for case in cases:
        _calibrate(case, budget_s)
    probes: list[float] = []
    for _ in range(repeats):
        if probe_threads > 1:
            _probe_capacity(probe_threads, probes)
        for case in cases:
            elapsed = case.run(case.steps)
            case.rates.append(case.n * case.steps / elapsed)
    if probe_threads > 1:
        _probe_capacity(probe_threads, probes)
    return probes


def _action_pool(rng: np.random.Generator, n: int, low: Any = -1.0, high: Any = 1.0) -> np.ndarray:
    """``ACTION_POOL`` batches of uniform actions (n, 3) float32 (cycled by the loops)."""
    return rng.uniform(low, high, (ACTION_POOL, n, 3)).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# 1. single environment


def _gym_loop(env: Any, actions: np.ndarray, seed: int) -> float:
    """µs per step of a Gymnasium env through ``actions`` (resets included), after a warm-up."""
    env.reset(seed=seed)
    for a in actions[:200]:
        if any(env.step(a)[2:4]):
            env.reset()
    env.reset(seed=seed)
    step, reset = env.step, env.reset
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return (time.perf_counter() - start) / len(actions) * 1e6


def _native_loop(native: Any, actions: np.ndarray) -> float:
    """µs per step of the bare ``_native.Env`` (its reset parses nothing)."""
    native.reset(0)
    step, reset = native.step, native.reset
    start = time.perf_counter()
    for a in actions:
        r = step(a)
        if r[2] or r[3]:
            reset(None)
    return (time.perf_counter() - start) / len(actions) * 1e6


def bench_single_env(s: BenchSettings) -> dict[str, Any]:
    """Section 1: single-environment step, the spherical actuator next to Pendulum-v1."""
    import gymnasium as gym

    import spherical_gym  # noqa: F401  (registers the ids)
    from spherical_gym import _native

    rng = np.random.default_rng(0)
    sph = gym.make(ENV_ID)
    pen = gym.make("Pendulum-v1")
    sph_actions = rng.uniform(-1.0, 1.0, (s.single_steps, 3)).astype(np.float32)
    pen_actions = rng.uniform(-2.0, 2.0, (s.single_steps, 1)).astype(np.float32)
    unwrapped = sph.unwrapped
    native = unwrapped.native  # type: ignore[attr-defined]
    config = unwrapped.config  # type: ignore[attr-defined]
    samples: dict[str, list[float]] = {k: [] for k in ("spherical", "pendulum", "unwrapped", "native")}
    for r in range(s.repeats + 2):  # two more: the ratio is the headline number
        samples["spherical"].append(_gym_loop(sph, sph_actions, seed=r))
        samples["pendulum"].append(_gym_loop(pen, pen_actions, seed=r))
        samples["unwrapped"].append(_gym_loop(unwrapped, sph_actions, seed=r))
        samples["native"].append(_native_loop(native, sph_actions))
    kernel_n1 = [1e6 / _native.kernel_throughput(config, 1, s.single_steps, 1) for _ in range(s.repeats)]
    sph.close()
    pen.close()
    med = {k: statistics.median(v) for k, v in samples.items()}
    # The layers are differences of the fastest repeats: under background load the minimum is the
    # least disturbed estimate of each layer's own cost (medians of differences go negative).
    low = {k: min(v) for k, v in samples.items()}
    rust_us = min(kernel_n1)
    return {
        "env_id": ENV_ID,
        "baseline_id": "Pendulum-v1",
        "steps_per_repeat": s.single_steps,
        "us_per_step": {k: _summary(v) for k, v in samples.items()},
        "ratio_spherical_over_pendulum": med["spherical"] / med["pendulum"],
        "layers_us": {
            "rust_env_step": rust_us,
            "binding": low["native"] - rust_us,
            "python_env_step": low["unwrapped"] - low["native"],
            "gymnasium_wrappers": low["spherical"] - low["unwrapped"],
            "total": low["spherical"],
        },
        "note": "uniform random actions, resets included; the ratio is of medians, the layers are "
        "differences of the fastest repeats (rust_env_step: _native.kernel_throughput at N=1)",
    }


# ---------------------------------------------------------------------------------------------
# 2./3. vector environments, NumPy plant and Rust kernel


def _timed_steps(step: Any, pool: Any) -> Any:
    """A ``run(steps) -> seconds`` closure stepping ``step`` with the pre-generated actions."""

    def run(steps: int) -> float:
        start = time.perf_counter()
        for k in range(steps):
            step(pool[k % ACTION_POOL])
        return time.perf_counter() - start

    return run


def _vector_case(n: int, threads: int, rng: np.random.Generator, warmup: int) -> _Case:
    from spherical_gym.vector import SphericalVectorEnv

    env = SphericalVectorEnv(num_envs=n, threads=threads)
    env.reset(seed=0)
    pool = _action_pool(rng, n)

    run = _timed_steps(env.step, pool)

    return _Case(f"native_t{threads}", n, run, min_steps=3, warmup=warmup)


def _sync_case(n: int, rng: np.random.Generator, warmup: int) -> _Case:
    import gymnasium as gym
    from gymnasium.vector import SyncVectorEnv

    env = SyncVectorEnv([lambda: gym.make(ENV_ID) for _ in range(n)])
    env.reset(seed=0)
    pool = _action_pool(rng, n)

    run = _timed_steps(env.step, pool)

    return _Case("sync", n, run, min_steps=2, warmup=warmup)


#: The NumPy plants of the vector section: case name -> ``numpy_plant.PLANT_VARIANTS`` key.
NUMPY_CASES = {"numpy": "general", "numpy_closed_form": "closed_form"}


def _numpy_case(name: str, n: int, torques: np.ndarray, config: Any) -> _Case:
    """The NumPy plant ``NUMPY_CASES[name]`` of ``n`` nominal plants stepped through ``torques``
    (``ACTION_POOL`` batches (n, 3), N·m)."""
    from spherical_gym.numpy_plant import PLANT_VARIANTS

    plant = PLANT_VARIANTS[NUMPY_CASES[name]](n, dt=config.dt_s, substeps=config.substeps)
    limit = config.workspace_beta_rad

    def run(steps: int) -> float:
        plant.reset()
        start = time.perf_counter()
        for k in range(steps):
            plant.step(torques[k % ACTION_POOL])
            out = np.abs(plant.q[:, 1]) > limit  # what an environment would do: reset those
            if out.any():
                plant.q[out] = 0.0
                plant.qd[out] = 0.0
                plant.actuator_torque[out] = 0.0
        return time.perf_counter() - start

    return _Case(name, n, run, min_steps=2)


def _kernel_case(n: int, threads: int, config: Any, warmup: int) -> _Case:
    from spherical_gym import _native

    bench = _native.KernelBench(config, n, threads, seed=0, autoreset_mode="next_step")
    return _Case(f"kernel_t{threads}", n, bench.run, min_steps=3, max_steps=1_000_000, warmup=warmup)


def bench_vector(s: BenchSettings) -> tuple[dict[str, Any], dict[str, Any]]:
    """Sections 2 and 3: env-steps/s of every batched implementation at every N."""
    from spherical_gym import _native

    config = _native.EnvConfig.preset(SCENARIO)
    rows: list[dict[str, Any]] = []
    kernel_rows: list[dict[str, Any]] = []
    for n in s.sizes:
        rng = np.random.default_rng(n)
        cases = [_vector_case(n, t, rng, s.warmup_steps) for t in s.threads]
        cases += [_kernel_case(n, t, config, s.warmup_steps) for t in s.threads]
        torques = _action_pool(rng, n).astype(np.float64) * np.asarray(config.torque_limit_nm)
        cases += [_numpy_case(name, n, torques, config) for name in NUMPY_CASES]
        if n <= s.sync_max_n:
            cases.append(_sync_case(n, rng, s.warmup_steps))
        probes = _measure_interleaved(cases, s.repeats, s.budget_s, max(s.threads))
        by = {c.name: c for c in cases}
        row: dict[str, Any] = {"n": n}
        if probes:
            row["host_parallel_capacity"] = _summary(probes)
        for name in [f"native_t{t}" for t in s.threads] + [*NUMPY_CASES, "sync"]:
            if name in by:
                row[name] = _summary(by[name].rates)
                row[name]["steps"] = by[name].steps
        rows.append(row)
        krow: dict[str, Any] = {"n": n}
        if probes:
            krow["host_parallel_capacity"] = row["host_parallel_capacity"]
        for t in s.threads:
            c = by[f"kernel_t{t}"]
            krow[f"kernel_t{t}"] = {**_summary(c.rates), "steps": c.steps}
        kernel_rows.append(krow)
        del cases, by
    vector = {
        "unit": "env-steps/s",
        "scenario": SCENARIO,
        "warmup_steps": s.warmup_steps,
        "rows": rows,
        "note": "native_tK: SphericalVectorEnv(num_envs=N, threads=K) (next-step autoreset, info "
        "dicts built); sync: gymnasium SyncVectorEnv of gymnasium.make(ENV_ID), measured up to "
        f"N={s.sync_max_n} only; numpy: spherical_gym.numpy_plant.NumpyPlant (plant only: RK4, "
        "mass matrix, B/C, friction, saturation, einsum and linalg.solve); numpy_closed_form: "
        "numpy_plant.ClosedFormPlant (the same plant with the explicit inverse of H, B·v_b + C·v_c "
        "term by term, (3, N) rows); both nominal, the same torques, plants leaving the workspace "
        "are reset; every "
        "case is warmed up by warmup_steps steps first so that episodes end and reset at their "
        "steady rate (uniform random actions from a pool of 16 batches)",
    }
    kernel = {
        "unit": "env-steps/s",
        "scenario": SCENARIO,
        "rows": kernel_rows,
        "note": "_native.KernelBench: a BatchEnv stepped in Rust, GIL released, no Python per step "
        "(the loop of _native.kernel_throughput); next-step autoreset; uniform random actions",
    }
    return vector, kernel


def check_numpy_plant(s: BenchSettings) -> dict[str, Any]:
    """Both NumPy plants against env-core's RK4 (``spherical_gym.plant.simulate``) and against
    each other, for the nominal rotor and for an asymmetric one with lag, gain errors, unbalance
    and 2 substeps. The general plant's results keep their historical keys (``nominal``,
    ``asymmetric_lag_unbalance_substeps2``); the closed-form one's are under ``closed_form`` and
    the comparison of the two under ``variants``."""
    from spherical_gym.numpy_plant import NOMINAL_PARAMS, check_against_rust, compare_variants

    asym = dict(NOMINAL_PARAMS)
    asym.update(
        inertia={"ixx": 3.0e-3, "iyy": 5.0e-3, "izz": 2.0e-3},
        torque_gain=[0.9, 1.1, 1.0],
        actuator_lag_s=2e-3,
        unbalance_nm=0.002,
    )
    cases: dict[str, dict[str, Any]] = {
        "nominal": {"seed": 0},
        "asymmetric_lag_unbalance_substeps2": {"seed": 1, "params": asym, "substeps": 2},
    }
    out: dict[str, Any] = {}
    closed: dict[str, Any] = {}
    variants: dict[str, Any] = {}
    for name, kw in cases.items():
        out[name] = check_against_rust(steps=s.check_steps, n=4, variant="general", **kw)
        closed[name] = check_against_rust(steps=s.check_steps, n=4, variant="closed_form", **kw)
        variants[name] = compare_variants(steps=s.check_steps, n=4, **kw)
    out["closed_form"] = closed
    out["variants"] = variants
    out["passed"] = bool(
        all(out[k]["passed"] and closed[k]["passed"] and variants[k]["passed"] for k in cases)
    )
    return out


# ---------------------------------------------------------------------------------------------
# 4. stable-baselines3


def _timed_step_wait(venv: Any) -> list[float]:
    """Wraps ``venv.step_wait`` to accumulate its duration; returns the accumulator."""
    acc = [0.0]
    inner = venv.step_wait

    def step_wait() -> Any:
        start = time.perf_counter()
        out = inner()
        acc[0] += time.perf_counter() - start
        return out

    venv.step_wait = step_wait
    return acc


def bench_sb3(s: BenchSettings) -> dict[str, Any]:
    """Section 4: PPO training throughput, native SB3 VecEnv next to DummyVecEnv."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from spherical_gym.sb3 import SphericalVecEnv

    torch_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    makers: dict[str, Callable[[], Any]] = {
        "spherical_vec_env": lambda: SphericalVecEnv(num_envs=s.ppo_envs, seed=0),
        "dummy_vec_env": lambda: DummyVecEnv([lambda: gym.make(ENV_ID) for _ in range(s.ppo_envs)]),
    }
    results: dict[str, dict[str, list[float]]] = {k: {"steps_per_s": [], "env_share": []} for k in makers}
    per_rollout = s.ppo_n_steps * s.ppo_envs
    total = max(per_rollout, (s.ppo_total // per_rollout) * per_rollout)
    try:
        for r in range(s.ppo_repeats):
            for name, make in makers.items():
                venv = make()
                acc = _timed_step_wait(venv)
                model = PPO(
                    "MlpPolicy",
                    venv,
                    n_steps=s.ppo_n_steps,
                    batch_size=s.ppo_batch_size,
                    n_epochs=s.ppo_n_epochs,
                    seed=r,
                    device="cpu",
                    verbose=0,
                )
                start = time.perf_counter()
                model.learn(total_timesteps=total)
                wall = time.perf_counter() - start
                results[name]["steps_per_s"].append(model.num_timesteps / wall)
                results[name]["env_share"].append(acc[0] / wall)
                venv.close()
    finally:
        torch.set_num_threads(torch_threads)
    out: dict[str, Any] = {
        "algorithm": "PPO MlpPolicy",
        "num_envs": s.ppo_envs,
        "total_timesteps": total,
        "n_steps": s.ppo_n_steps,
        "n_epochs": s.ppo_n_epochs,
        "batch_size": s.ppo_batch_size,
        "torch_threads": 1,
        "note": "steps/s = timesteps / wall time of learn(); env_share = time in VecEnv.step_wait / "
        "wall time",
    }
    for name, res in results.items():
        out[name] = {"steps_per_s": _summary(res["steps_per_s"]), "env_share": _summary(res["env_share"])}
    out["speedup"] = (
        out["spherical_vec_env"]["steps_per_s"]["median"] / out["dummy_vec_env"]["steps_per_s"]["median"]
    )
    return out


# ---------------------------------------------------------------------------------------------
# 5. closed-loop evaluation


def bench_evaluation(s: BenchSettings) -> dict[str, Any]:
    """Section 5: closed-loop episodes per second of the reference controllers in Rust."""
    from spherical_gym import _native, baselines

    config = _native.EnvConfig.preset(SCENARIO)
    seeds = list(range(s.eval_episodes))
    samples: dict[str, dict[int, list[float]]] = {c: {t: [] for t in s.threads} for c in CONTROLLERS}
    baselines.evaluate(CONTROLLERS[0], config, seeds[:1], threads=1)  # warm-up
    probes: list[float] = []
    for _ in range(s.eval_repeats):
        if max(s.threads) > 1:
            _probe_capacity(max(s.threads), probes)
        for ctrl in CONTROLLERS:
            for t in s.threads:
                start = time.perf_counter()
                baselines.evaluate(ctrl, config, seeds, threads=t)
                samples[ctrl][t].append(len(seeds) / (time.perf_counter() - start))
    rows = []
    for ctrl in CONTROLLERS:
        row: dict[str, Any] = {"controller": ctrl}
        for t in s.threads:
            row[f"t{t}"] = _summary(samples[ctrl][t])
        row["thread_speedup"] = row[f"t{s.threads[-1]}"]["median"] / row[f"t{s.threads[0]}"]["median"]
        row["us_per_control_step_t1"] = 1e6 / (row[f"t{s.threads[0]}"]["median"] * config.horizon_steps)
        rows.append(row)
    if max(s.threads) > 1:
        _probe_capacity(max(s.threads), probes)
    return {
        "unit": "episodes/s",
        "host_parallel_capacity": _summary(probes) if probes else None,
        "scenario": SCENARIO,
        "episode_s": config.horizon_s,
        "steps_per_episode": config.horizon_steps,
        "episodes_per_call": len(seeds),
        "rows": rows,
    }


# ---------------------------------------------------------------------------------------------
# 6. memory


def _status_kib(field_name: str) -> int:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith(field_name + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{field_name} not in /proc/self/status")


def _memory_probe(n: int) -> dict[str, Any]:
    """Run in a fresh process: RSS (KiB) before and after creating and stepping an N-env batch."""
    import gymnasium  # noqa: F401  (imported before the baseline, like the package)

    from spherical_gym import _native

    config = _native.EnvConfig.preset(SCENARIO)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (4, n, 3))
    small = _native.BatchEnv(config, 1)  # first-use allocations (module, pools) before the baseline
    small.step(actions[0, :1])
    del small
    base = _status_kib("VmRSS")
    batch = _native.BatchEnv(config, n, seed=0)
    created = _status_kib("VmRSS")
    obs = batch.reset(0)
    out = None
    for k in range(20):
        out = batch.step(actions[k % 4])
    stepped = _status_kib("VmRSS")
    hwm = _status_kib("VmHWM")
    output_bytes = sum(int(a.nbytes) for a in out or ()) + int(obs.nbytes)
    return {
        "n": n,
        "rss_base_kib": base,
        "rss_created_kib": created,
        "rss_stepped_kib": stepped,
        "hwm_kib": hwm,
        "live_output_bytes": output_bytes,
    }


def bench_memory(s: BenchSettings) -> dict[str, Any]:
    """Section 6: RSS growth of an N-env batch (child process) and the Rust state per env."""
    from spherical_gym import _native

    code = (
        "import json; from spherical_gym.bench import _memory_probe; "
        f"print(json.dumps(_memory_probe({s.memory_n})))"
    )
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env, timeout=600
    )
    probe = json.loads(proc.stdout.strip().splitlines()[-1])
    n = probe["n"]
    grown = (probe["rss_stepped_kib"] - probe["rss_base_kib"]) * 1024
    per_env = grown / n
    outputs_per_env = probe["live_output_bytes"] / n
    return {
        **probe,
        "rss_growth_bytes_per_env": per_env,
        "rss_growth_created_bytes_per_env": (probe["rss_created_kib"] - probe["rss_base_kib"]) * 1024 / n,
        "output_buffer_bytes_per_env": outputs_per_env,
        "rss_growth_beyond_outputs_bytes_per_env": per_env - outputs_per_env,
        "env_state_bytes": _native.env_state_bytes(),
        "env_state_breakdown": dict(_native.env_state_breakdown()),
    }


# ---------------------------------------------------------------------------------------------
# profile of one step


def bench_profile(s: BenchSettings, single: dict[str, Any]) -> dict[str, Any]:
    """Where the time of one step goes: Rust pieces (timed in Rust) and the Python layers."""
    from spherical_gym import _native

    config = _native.EnvConfig.preset(SCENARIO)
    runs = [dict(_native.hot_path_profile(config, iters=s.profile_iters)) for _ in range(3)]
    rust = {k: statistics.median(r[k] for r in runs) for k in runs[0] if k != "substeps"}
    layers = single["layers_us"]
    env_step_ns = rust["env_step"]
    rk4 = rust["rk4_advance"]
    evals = 4 * int(runs[0]["substeps"]) * rust["dynamics_eval"]
    return {
        "rust_ns": rust,
        "per_step_ns": {
            "dynamics (4 evaluations of q̈)": evals,
            "RK4 combination": rk4 - evals,
            "observation encoding": rust["observation_encode"],
            "rest of Env::step": env_step_ns - rk4 - rust["observation_encode"],
            "PyO3 binding": layers["binding"] * 1e3,
            "Python env.step": layers["python_env_step"] * 1e3,
            "Gymnasium wrappers": layers["gymnasium_wrappers"] * 1e3,
        },
        "pieces": {
            "dynamics (4 evaluations of q̈)": "friction, unbalance, H, B, C, Cholesky solve (per RK4 step)",
            "RK4 combination": "rk4_advance minus its dynamics evaluations: stage sums, actuator lag",
            "observation encoding": "observation::encode: wraps, sin/cos, scaling, float32",
            "rest of Env::step": "trajectory sample, sensors, disturbance, reward, metrics, checks, resets",
            "PyO3 binding": "_native.Env.step minus Rust: call, action validation, arrays, reward-term dict",
            "Python env.step": "SphericalActuatorEnv.step minus _native.Env.step: info dict, floats",
            "Gymnasium wrappers": "gymnasium.make's OrderEnforcing and PassiveEnvChecker",
        },
        "note": "Rust pieces timed in Rust on states the environment visits (hot_path_profile); "
        "Python layers from section 1 (differences of the fastest repeats, noisy under load)",
    }


# ---------------------------------------------------------------------------------------------
# targets


def _row(rows: list[dict[str, Any]], n: int) -> dict[str, Any] | None:
    return next((r for r in rows if r["n"] == n), None)


ISSUE = "issue 14"
EARLIER = "earlier target"


#: A figure whose repeats' fastest and slowest differ by more than this factor was measured on an
#: unsteady host: the machine's own speed moved during the run (shared guests slow to about half
#: for seconds at a time), so its median may describe a slowed machine. The report says so next
#: to the target and gives the figure of the fastest repeats beside the median's.
UNSTEADY_SPREAD = 1.3

#: A two-thread figure measured while the host gave its two threads less than this many cores'
#: worth of compute (the median of `_native.parallel_capacity` probes between its repeats) is
#: marked as limited by the host: no batch scales past the cores it is given.
MIN_PARALLEL_CAPACITY = 1.8


def _spread(*summaries: dict[str, Any]) -> float | None:
    """The largest max/min over the repeats of the measurements a figure is computed from (None
    when none of them carries its spread)."""
    ratios = [s["max"] / s["min"] for s in summaries if s.get("min", 0) > 0 and "max" in s]
    return max(ratios) if ratios else None


def _fastest(summary: dict[str, Any]) -> float | None:
    return summary.get("max")


def _ratio_of_fastest(a: dict[str, Any], b: dict[str, Any]) -> float | None:
    """max(a)/max(b): a ratio of rates at both sides' least disturbed repeats."""
    fa, fb = _fastest(a), _fastest(b)
    return fa / fb if fa is not None and fb else None


def _target(
    value: float,
    threshold: float,
    op: str,
    at: str,
    note: str = "",
    source: str = ISSUE,
    spread: float | None = None,
    fastest: float | None = None,
    capacity: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One target. ``value`` (from medians) decides ``met``; ``spread`` is :func:`_spread` of the
    measurements behind it (None for exact ones), ``steady`` whether it is at most
    :data:`UNSTEADY_SPREAD`, and ``fastest`` the same figure from the fastest repeats, with
    ``fastest_met``, so that a miss on a slowed host reads as one. For a two-thread figure,
    ``capacity`` is the summary of the host's parallel capacity probed during its measurement:
    ``host_capacity`` its median and ``host_limited`` whether that is below
    :data:`MIN_PARALLEL_CAPACITY` (the host did not give the threads two cores' worth)."""
    host = None if capacity is None else float(capacity["median"])

    def meets(v: float) -> bool:
        return v <= threshold if op == "<=" else v >= threshold

    return {
        "value": float(value),
        "threshold": threshold,
        "op": op,
        "met": bool(meets(value)),
        "at": at,
        "note": note,
        "source": source,
        "spread": spread,
        "steady": spread is None or spread <= UNSTEADY_SPREAD,
        "fastest": fastest,
        "fastest_met": None if fastest is None else bool(meets(fastest)),
        "host_capacity": host,
        "host_limited": host is not None and host < MIN_PARALLEL_CAPACITY,
    }


def _ratio_target(
    num: dict[str, Any],
    den: dict[str, Any],
    threshold: float,
    at: str,
    note: str = "",
    source: str = ISSUE,
    capacity: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A ``>=`` target on the ratio of two measured rates: medians for the value, with the spread
    of both and the ratio of their fastest repeats."""
    return _target(
        num["median"] / den["median"],
        threshold,
        ">=",
        at,
        note,
        source,
        _spread(num, den),
        _ratio_of_fastest(num, den),
        capacity,
    )


def evaluate_targets(report: dict[str, Any]) -> dict[str, Any]:
    """Each performance target as ``{value, threshold, op, met, at, note, source}`` plus the
    host's word on it (``spread``, ``steady``, ``fastest``, ``fastest_met``, ``host_capacity``,
    ``host_limited``; see :func:`_target`).

    ``source`` is ``"issue 14"`` for the targets of issue 14 (measured against the closed-form
    NumPy plant, ``numpy_closed_form``) and ``"earlier target"`` for the earlier ones that still
    apply (against the general NumPy plant and SyncVectorEnv, the Python overhead, the RSS); the
    issue's come first. A quick run evaluates the N-dependent ones at its largest N (``note``).
    """
    quick = report["settings"]["quick"]
    rows, krows = report["vector"]["rows"], report["kernel"]["rows"]
    sizes = [r["n"] for r in rows]
    note = "quick run: evaluated at a smaller N than the target names" if quick else ""

    def pick(n: int) -> int:
        """N itself when measured, else the largest measured size below it."""
        return n if n in sizes else max([x for x in sizes if x <= n] or [min(sizes)])

    targets: dict[str, Any] = {}
    n = pick(1024)
    row, krow = _row(rows, n), _row(krows, n)
    assert row is not None and krow is not None
    at_note = note if n != 1024 else ""
    cf = row["numpy_closed_form"]
    targets["native_vector_1t_vs_numpy_closed_form"] = _ratio_target(
        row["native_t1"], cf, 2.0, f"N={n}, full step vs bare plant", at_note
    )
    targets["kernel_1t_vs_numpy_closed_form"] = _ratio_target(krow["kernel_t1"], cf, 5.0, f"N={n}", at_note)
    big = [r["n"] for r in krows if r["n"] >= 4096] or [max(sizes)]
    big_note = note if max(big) < 4096 else ""
    for label, table, key in (("kernel", krows, "kernel"), ("vector_env", rows, "native")):
        ratios = []
        for m in big:
            r = _row(table, m)
            assert r is not None
            ratios.append((m, r[f"{key}_t2"], r[f"{key}_t1"], r.get("host_parallel_capacity")))
        worst = min(ratios, key=lambda x: x[1]["median"] / x[2]["median"])
        each = ", ".join(f"{t2['median'] / t1['median']:.2f} at N={m}" for m, t2, t1, _ in ratios)
        _, t2, t1, capacity = worst
        targets[f"two_threads_vs_one_{label}"] = _ratio_target(
            t2, t1, 1.8, f"worst over N in {big}: {each}", big_note, capacity=capacity
        )
    targets["single_env_step_vs_pendulum"] = _target(
        report["single_env"]["ratio_spherical_over_pendulum"], 0.25, "<=", "µs/step, spherical / Pendulum-v1"
    )
    ev = report["evaluation"]
    threads = max(report["settings"]["threads"])
    episode = f"{ev['episode_s']:g}-s episodes at {ev['steps_per_episode'] / ev['episode_s']:g} Hz"
    for erow in ev["rows"]:
        ctrl = erow["controller"]
        rate = erow[f"t{threads}"]
        targets[f"closed_loop_{ctrl}_episodes_per_s"] = _target(
            rate["median"],
            400.0 if ctrl == "aflsmc" else 1000.0,
            ">=",
            f"episodes/s, {threads} threads, {episode}",
            "; ".join(
                ([f"quick run: {ev['episodes_per_call']} episodes per call"] if quick else [])
                + ([] if threads == 2 else ["measured with another thread count than the target's 2"])
            ),
            spread=_spread(rate),
            fastest=_fastest(rate),
            capacity=ev.get("host_parallel_capacity") if threads > 1 else None,
        )
    mem = report["memory"]
    targets["rust_state_per_env"] = _target(
        mem["env_state_bytes"], 1024.0, "<=", "bytes/env (_native.env_state_bytes)"
    )
    # Earlier targets that still make sense next to the issue's.
    general = row["numpy"]
    targets["kernel_1t_vs_numpy_general"] = _ratio_target(
        krow["kernel_t1"], general, 3.0, f"N={n}", at_note, EARLIER
    )
    targets["native_vector_1t_vs_numpy_general"] = _ratio_target(
        row["native_t1"], general, 1.0, f"N={n}", at_note, EARLIER
    )
    sync_sizes = [r["n"] for r in rows if "sync" in r]
    ns = n if n in sync_sizes else max(sync_sizes)
    srow = _row(rows, ns)
    assert srow is not None
    targets["native_vector_1t_vs_sync_vector"] = _ratio_target(
        srow["native_t1"], srow["sync"], 50.0, f"N={ns}", note if ns != 1024 else "", EARLIER
    )
    n4 = pick(4096)
    kr, vr = _row(krows, n4), _row(rows, n4)
    assert kr is not None and vr is not None
    targets["python_overhead_vector_vs_kernel"] = _ratio_target(
        vr["native_t1"], kr["kernel_t1"], 0.70, f"N={n4}, 1 thread", note if n4 != 4096 else "", EARLIER
    )
    targets["memory_per_env"] = _target(
        max(mem["env_state_bytes"], mem["rss_growth_beyond_outputs_bytes_per_env"]),
        1024.0,
        "<=",
        f"bytes/env, max of Rust state and RSS growth beyond output buffers, N={mem['n']}",
        "target: well under 1 KiB",
        EARLIER,
    )
    return targets


# ---------------------------------------------------------------------------------------------
# report


def _machine() -> dict[str, Any]:
    model = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    versions: dict[str, str] = {}
    for mod in ("numpy", "gymnasium", "stable_baselines3", "torch"):
        try:
            versions[mod] = __import__(mod).__version__
        except ImportError:
            versions[mod] = "missing"
    from spherical_gym import _native

    return {
        "nproc": os.cpu_count(),
        "cpu_model": model,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "spherical_gym": _native.__version__,
        **versions,
    }


def _fmt_rate(x: float | None) -> str:
    if x is None:
        return "–"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def format_report(report: dict[str, Any]) -> str:
    """The report as Markdown tables (printed by ``spherical-gym bench``)."""
    lines: list[str] = []
    m = report["machine"]
    load = report["loadavg"]
    lines.append(
        f"machine: {m['nproc']} CPUs, {m['cpu_model']}; load average {load['start'][0]:.2f} at start, "
        f"{load['end'][0]:.2f} at end; {'quick' if report['settings']['quick'] else 'full'} run, "
        f"{report['elapsed_s']:.0f} s"
    )
    se = report["single_env"]
    u = se["us_per_step"]
    lines += [
        "",
        "### 1. Single environment (µs/step, median)",
        "",
        "| env | µs/step | ratio |",
        "|---|---:|---:|",
        f"| gymnasium.make({ENV_ID!r}) | {u['spherical']['median']:.2f} | "
        f"{se['ratio_spherical_over_pendulum']:.3f} |",
        f"| gymnasium.make('Pendulum-v1') | {u['pendulum']['median']:.2f} | 1 |",
        f"| SphericalActuatorEnv (unwrapped) | {u['unwrapped']['median']:.2f} | |",
        f"| _native.Env | {u['native']['median']:.2f} | |",
        f"| Rust Env::step alone | {se['layers_us']['rust_env_step']:.2f} | |",
    ]
    rows, krows = report["vector"]["rows"], report["kernel"]["rows"]
    lines += [
        "",
        "### 2./3. Batched stepping (env-steps/s, median)",
        "",
        "| N | Rust kernel 1t | Rust kernel 2t | vector env 1t | vector env 2t | NumPy closed-form "
        "| NumPy general | SyncVectorEnv | kernel/NumPy-cf | vec/NumPy-cf | NumPy cf/general | vec/Sync "
        "| vec/kernel | kernel 2t/1t | vec 2t/1t |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row, krow in zip(rows, krows, strict=True):
        k1, k2 = krow["kernel_t1"]["median"], krow["kernel_t2"]["median"]
        v1, v2 = row["native_t1"]["median"], row["native_t2"]["median"]
        npy_cf, npy = row["numpy_closed_form"]["median"], row["numpy"]["median"]
        sync = row["sync"]["median"] if "sync" in row else None
        lines.append(
            f"| {row['n']} | {_fmt_rate(k1)} | {_fmt_rate(k2)} | {_fmt_rate(v1)} | {_fmt_rate(v2)} | "
            f"{_fmt_rate(npy_cf)} | {_fmt_rate(npy)} | {_fmt_rate(sync)} | {k1 / npy_cf:.2f} | "
            f"{v1 / npy_cf:.2f} | {npy_cf / npy:.2f} | {'–' if sync is None else f'{v1 / sync:.0f}'} | "
            f"{v1 / k1:.2f} | {k2 / k1:.2f} | {v2 / v1:.2f} |"
        )
    lines += [
        "",
        "NumPy-cf: the closed-form NumPy plant (numpy_plant.ClosedFormPlant), the yardstick of the "
        "targets; NumPy general: numpy_plant.NumpyPlant (einsum, linalg.solve). Both are the bare "
        "plant; the kernel and the vector env run the full step.",
    ]
    sb = report["sb3"]
    lines += [
        "",
        f"### 4. stable-baselines3 PPO ({sb['num_envs']} envs, {sb['total_timesteps']} steps)",
        "",
        "| VecEnv | steps/s | share of time in step_wait |",
        "|---|---:|---:|",
        f"| SphericalVecEnv | {sb['spherical_vec_env']['steps_per_s']['median']:.0f} | "
        f"{100 * sb['spherical_vec_env']['env_share']['median']:.1f} % |",
        f"| DummyVecEnv of gymnasium.make | {sb['dummy_vec_env']['steps_per_s']['median']:.0f} | "
        f"{100 * sb['dummy_vec_env']['env_share']['median']:.1f} % |",
        f"| speed-up | {sb['speedup']:.2f}× | |",
    ]
    ev = report["evaluation"]
    lines += [
        "",
        f"### 5. Closed-loop evaluation in Rust ({ev['episode_s']:.0f} s episodes, episodes/s)",
        "",
        "| controller | 1 thread | 2 threads | 2t/1t | µs per control step (1t) |",
        "|---|---:|---:|---:|---:|",
    ]
    for row in ev["rows"]:
        lines.append(
            f"| {row['controller']} | {row['t1']['median']:.1f} | {row['t2']['median']:.1f} | "
            f"{row['thread_speedup']:.2f} | {row['us_per_control_step_t1']:.2f} |"
        )
    mem = report["memory"]
    lines += [
        "",
        f"### 6. Memory ({mem['n']} environments)",
        "",
        f"- Rust state per environment: {mem['env_state_bytes']} B "
        f"({', '.join(f'{k} {v}' for k, v in mem['env_state_breakdown'].items())})",
        f"- RSS growth: {mem['rss_growth_bytes_per_env']:.0f} B/env created and stepped "
        f"({mem['rss_growth_created_bytes_per_env']:.0f} B/env after creation), of which live output "
        f"buffers {mem['output_buffer_bytes_per_env']:.0f} B/env; peak RSS {mem['hwm_kib'] / 1024:.1f} MiB",
    ]
    chk = report["numpy_check"]
    asym = "asymmetric_lag_unbalance_substeps2"

    def dq(c: dict[str, Any]) -> str:
        return f"{c['nominal']['max_abs_diff_q_rad']:.1e} / {c[asym]['max_abs_diff_q_rad']:.1e}"

    lines += [
        "",
        f"NumPy plants vs Rust (plant.simulate, {chk['nominal']['steps']} steps), max |Δq| in rad, "
        "nominal / asymmetric with lag, unbalance and 2 substeps: general "
        f"{dq(chk)}, closed-form {dq(chk['closed_form'])}, general vs closed-form "
        f"{dq(chk['variants'])}: {'passed' if chk['passed'] else 'FAILED'}",
        "",
        "### Profile of one step (ns)",
        "",
        "| piece | ns |",
        "|---|---:|",
    ]
    for k, v in report["profile"]["per_step_ns"].items():
        # A layer is the difference of two medians measured apart; below zero, its cost is under
        # their noise (the JSON keeps the raw difference).
        lines.append(f"| {k} | {v:.0f} |" if v >= 0 else f"| {k} | < noise ({v:.0f}) |")
    lines += [
        "",
        "### Targets",
        "",
        "| target | source | value | threshold | at | met | repeats |",
        "|---|---|---:|---:|---|---|---|",
    ]
    unsteady = []
    for name, t in report["targets"].items():
        lines.append(
            f"| {name} | {t['source']} | {t['value']:.3g} | {t['op']} {t['threshold']:g} | {t['at']} | "
            f"{'met' if t['met'] else 'NOT MET'} | {_repeats_cell(t)} |"
        )
        if not t.get("steady", True):
            unsteady.append(name)
    limited = {name: t["host_capacity"] for name, t in report["targets"].items() if t.get("host_limited")}
    if limited:
        lines += [
            "",
            f"HOST SHARED: while {len(limited)} two-thread figures were measured the host gave their "
            "two threads "
            + ", ".join(f"x{c:.2f} ({name})" for name, c in limited.items())
            + f" of one thread's compute (median of `_native.parallel_capacity` snapshots between "
            f"the repeats; below x{MIN_PARALLEL_CAPACITY:g}): they were measured on a shared host, and "
            "a miss among them says nothing about the code (no batch scales past the cores it is "
            "given).",
        ]
    if unsteady:
        lines += [
            "",
            f"UNSTEADY HOST: the repeats of {len(unsteady)} of these figures differ by more than "
            f"x{UNSTEADY_SPREAD:g} ({', '.join(unsteady)}): the machine's speed moved during the run, "
            "so a median may describe a slowed machine. The repeats column gives the figure of the "
            "fastest repeats; rerun on an idle, dedicated host before concluding.",
        ]
    return "\n".join(lines)


def _repeats_cell(t: dict[str, Any]) -> str:
    """The targets table's spread column: empty for exact figures, the spread, and for an unsteady
    one the figure of the fastest repeats with whether it meets the threshold."""
    spread = t.get("spread")
    host = f"; host capacity x{t['host_capacity']:.2f}" if t.get("host_capacity") is not None else ""
    if spread is None:
        return host.removeprefix("; ")
    if t["steady"]:
        return f"x{spread:.2f}{host}"
    fastest = f"{t['fastest']:.3g} ({'met' if t['fastest_met'] else 'not met'})"
    return f"x{spread:.2f} UNSTEADY, fastest repeats {fastest}{host}"


def run_benchmarks(out: Path, quick: bool = False) -> dict[str, Any]:
    """Runs every section, writes the JSON report to ``out`` atomically, prints the tables."""
    from spherical_gym.evaluation.io import atomic_write_json

    s = BenchSettings.quick_settings() if quick else BenchSettings.full()
    start = time.perf_counter()
    load_start = os.getloadavg()
    report: dict[str, Any] = {
        "version": 1,
        "settings": {
            "quick": s.quick,
            "repeats": s.repeats,
            "budget_s": s.budget_s,
            "sizes": list(s.sizes),
            "sync_max_n": s.sync_max_n,
            "threads": list(s.threads),
        },
        "method": "one run; interleaved repeats (round-robin over the implementations of a size), "
        "medians; ratios between implementations measured side by side; nothing extrapolated",
        "machine": _machine(),
    }
    timings: dict[str, float] = {}

    def section(name: str, fn: Callable[[], Any]) -> Any:
        t0 = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - t0
        return value

    report["numpy_check"] = section("numpy_check", lambda: check_numpy_plant(s))
    report["single_env"] = section("single_env", lambda: bench_single_env(s))
    report["vector"], report["kernel"] = section("vector_kernel", lambda: bench_vector(s))
    report["sb3"] = section("sb3", lambda: bench_sb3(s))
    report["evaluation"] = section("evaluation", lambda: bench_evaluation(s))
    report["memory"] = section("memory", lambda: bench_memory(s))
    report["profile"] = section("profile", lambda: bench_profile(s, report["single_env"]))
    report["targets"] = evaluate_targets(report)
    report["loadavg"] = {"start": list(load_start), "end": list(os.getloadavg())}
    report["section_seconds"] = timings
    report["elapsed_s"] = time.perf_counter() - start
    out = Path(out)
    atomic_write_json(out, report)
    print(format_report(report))
    print(f"\nwrote {out}")
    return report
