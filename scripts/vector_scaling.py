"""Issue 14's vector-env scaling, measured small: what ``spherical-gym bench`` reports for the
vector env, without the rest of the bench.

Per N (default 1024, 4096, 16384), interleaved (A, B, C, A, B, C, ...), ``--repeats`` times,
medians:

- wall clock, env-steps/s: ``SphericalVectorEnv.step`` on threads 1 and 2, the Rust kernel alone
  (``_native.KernelBench``) on threads 1 and 2, and the closed-form NumPy plant
  (``numpy_plant.ClosedFormPlant``, bench.py's ``numpy_closed_form`` case);
- CPU time per step (robust to background load): the vector env and the kernel on threads 1, and
  the NumPy plant; their difference is the vector env's overhead over the kernel (the binding and
  Python side of a step: actions, output and info arrays, the info dict).

From the CPU times it projects the 2-thread speedup if all of that overhead stayed on the calling
thread: ``t1 / (overhead + kernel / s)`` with ``s`` the kernel's own 2-thread speedup
(``--kernel-scaling``, default the wall-clock one measured here; on a loaded machine pass the one
of an idle run). Part of the overhead (the info arrays' zero-fill) runs on the batch's threads, so
the projection is a lower bound. (The calling thread's own CPU time on threads 2 no longer
separates the two: it steps runs of environments itself.)

Usage: ``python scripts/vector_scaling.py [--sizes 1024,4096,16384] [--repeats 5] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable

import numpy as np

from spherical_gym import _native
from spherical_gym.bench import ACTION_POOL, _action_pool, _kernel_case, _numpy_case
from spherical_gym.vector import SphericalVectorEnv

#: Seconds one wall-clock measurement of one case lasts.
BUDGET_S = 0.4


def _vector_runner(
    env: SphericalVectorEnv, pool: np.ndarray, clock: Callable[[], float]
) -> Callable[[int], float]:
    """``run(steps) -> seconds of clock`` stepping ``env`` through the action pool."""

    def run(steps: int) -> float:
        step = env.step
        start = clock()
        for k in range(steps):
            step(pool[k % ACTION_POOL])
        return clock() - start

    return run


def _process_cpu(run: Callable[[int], float]) -> Callable[[int], float]:
    """``run`` timed by the process's CPU time instead of its own clock."""

    def timed(steps: int) -> float:
        start = time.process_time()
        run(steps)
        return time.process_time() - start

    return timed


def measure(n: int, repeats: int) -> dict[str, float]:
    """Medians at N = ``n``: ``*_rate`` env-steps/s (wall), ``*_cpu_us`` CPU µs per step."""
    config = _native.EnvConfig.preset("uncertain")
    pool = _action_pool(np.random.default_rng(n), n)
    envs = {t: SphericalVectorEnv(num_envs=n, threads=t) for t in (1, 2)}
    for env in envs.values():
        env.reset(seed=0)
    torques = pool.astype(np.float64) * np.asarray(config.torque_limit_nm)
    kernels = {t: _kernel_case(n, t, config, 0).run for t in (1, 2)}
    numpy_run = _numpy_case("numpy_closed_form", n, torques, config).run
    wall: dict[str, Callable[[int], float]] = {
        "vec_t1": _vector_runner(envs[1], pool, time.perf_counter),
        "vec_t2": _vector_runner(envs[2], pool, time.perf_counter),
        "kernel_t1": kernels[1],
        "kernel_t2": kernels[2],
        "numpy_cf": numpy_run,
    }
    cpu: dict[str, Callable[[int], float]] = {
        "vec_t1": _process_cpu(wall["vec_t1"]),
        "kernel_t1": _process_cpu(kernels[1]),
        "numpy_cf": _process_cpu(numpy_run),
    }
    warm = max(20, 400_000 // n)  # episodes end and reset at their steady rate
    steps: dict[str, int] = {}
    for name, run in wall.items():
        run(3 if name == "numpy_cf" else warm)
        steps[name] = max(3, int(BUDGET_S / (run(4) / 4)))
    cpu_steps = {"vec_t1": steps["vec_t1"]}
    cpu_steps |= {"kernel_t1": steps["kernel_t1"], "numpy_cf": steps["numpy_cf"]}
    rates: dict[str, list[float]] = {k: [] for k in wall}
    cpus: dict[str, list[float]] = {k: [] for k in cpu}
    for _ in range(repeats):
        for name, run in wall.items():
            rates[name].append(n * steps[name] / run(steps[name]))
        for name, run in cpu.items():
            cpus[name].append(run(cpu_steps[name]) / cpu_steps[name] * 1e6)
    out = {f"{k}_rate": statistics.median(v) for k, v in rates.items()}
    out |= {f"{k}_cpu_us": statistics.median(v) for k, v in cpus.items()}
    return out


def summary(n: int, m: dict[str, float], kernel_scaling: float | None) -> str:
    """One N's lines of the report."""
    s = m["kernel_t2_rate"] / m["kernel_t1_rate"] if kernel_scaling is None else kernel_scaling
    t1, kernel = m["vec_t1_cpu_us"], m["kernel_t1_cpu_us"]
    overhead = t1 - kernel
    projected = t1 / (overhead + kernel / s)
    return (
        f"N={n}: wall env-steps/s: vec t1 {m['vec_t1_rate']:.3g}, t2 {m['vec_t2_rate']:.3g} "
        f"({m['vec_t2_rate'] / m['vec_t1_rate']:.2f}x); kernel t1 {m['kernel_t1_rate']:.3g}, t2 "
        f"{m['kernel_t2_rate']:.3g} ({m['kernel_t2_rate'] / m['kernel_t1_rate']:.2f}x); NumPy-cf "
        f"{m['numpy_cf_rate']:.3g} (vec t1 {m['vec_t1_rate'] / m['numpy_cf_rate']:.2f}x)\n"
        f"  CPU us/step: vec t1 {t1:.0f}, kernel t1 {kernel:.0f}, overhead {overhead:.0f} "
        f"({overhead / t1:.1%}), NumPy-cf {m['numpy_cf_cpu_us']:.0f} (vec t1 "
        f"{m['numpy_cf_cpu_us'] / t1:.2f}x); projected t2/t1 at kernel scaling {s:.2f}, overhead "
        f"serial: {projected:.2f}"
    )


def main() -> None:
    """Command-line entry point (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="1024,4096,16384", help="comma-separated N")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats (>= 1)")
    parser.add_argument("--kernel-scaling", type=float, default=None, help="kernel 2-thread speedup")
    parser.add_argument("--json", action="store_true", help="print the medians as one JSON line")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    sizes = [int(x) for x in args.sizes.split(",")]
    results = {n: measure(n, args.repeats) for n in sizes}
    if args.json:
        print(json.dumps({"load": os.getloadavg(), **{str(n): m for n, m in results.items()}}))
        return
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    for n, m in results.items():
        print(summary(n, m, args.kernel_scaling))


if __name__ == "__main__":
    main()
