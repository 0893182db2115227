"""Soak test of the native vector environment (not part of CI).

Steps ``SphericalVectorEnv`` (the Gymnasium vector env over the Rust batch, next-step autoreset,
full info dicts) through every scenario preset with seeded uniform random actions in [-1, 1] and
watches for

- non-finite values in observations and rewards (the environment keeps the last finite
  observation when the plant diverges, so any is a defect),
- memory growth: resident set size (``VmRSS``/``VmHWM`` of /proc/self/status) sampled over time,
- throughput: env-steps per second, including drawing the actions and the checks.

The requested env-steps are split evenly over the presets; each preset runs whole batch steps, so
up to ``num_envs - 1`` more steps per preset may run than requested. Prints a summary table and
writes the full record (samples included) as JSON. Exits 1 when a non-finite value was seen.

    .venv/bin/python scripts/soak.py                      # 10^8 env-steps, results/soak.json
    .venv/bin/python scripts/soak.py --steps 10000 --out /tmp/soak.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from spherical_gym import SCENARIO_PRESETS, TERMINATION_NAMES, SphericalVectorEnv, __version__

MIB = 1024 * 1024


def memory_mib() -> dict[str, float]:
    """Current (``VmRSS``) and peak (``VmHWM``) resident set size of this process, MiB (Linux)."""
    out: dict[str, float] = {}
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) * 1024 / MIB  # reported in kB
    return {"rss_mib": out["VmRSS"], "peak_mib": out["VmHWM"]}


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages (the machine may be shared)."""
    return [round(x, 2) for x in os.getloadavg()]


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (``1e8`` allowed)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if not value.is_integer() or not 1 <= value <= 2**53:
        raise argparse.ArgumentTypeError(f"expected an integer in [1, 2^53], got {text!r}")
    return int(value)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=positive_int, default=10**8, help="env-steps in all (default 1e8)")
    parser.add_argument("--num-envs", type=positive_int, default=1024, help="environments per batch")
    parser.add_argument("--threads", type=int, default=1, help="stepping threads (1: calling thread)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the environments and the actions")
    parser.add_argument(
        "--scenarios",
        default=",".join(SCENARIO_PRESETS),
        help=f"comma-separated presets (default all: {','.join(SCENARIO_PRESETS)})",
    )
    parser.add_argument("--sample-every", type=float, default=5.0, help="seconds between RSS samples")
    parser.add_argument("--out", type=Path, default=Path("results/soak.json"), help="JSON record")
    args = parser.parse_args(argv)
    args.scenarios = [s for s in args.scenarios.split(",") if s]
    unknown = [s for s in args.scenarios if s not in SCENARIO_PRESETS]
    if unknown or not args.scenarios:
        parser.error(f"--scenarios: unknown {unknown}; valid: {', '.join(SCENARIO_PRESETS)}")
    if args.threads < 0:
        parser.error("--threads: expected an integer >= 0 (0 = every core)")
    if not args.sample_every > 0:
        parser.error("--sample-every: expected a positive number of seconds")
    return args


def soak_scenario(
    scenario: str,
    index: int,
    env_steps: int,
    args: argparse.Namespace,
    samples: list[dict[str, float]],
    clock: dict[str, float],
) -> dict[str, Any]:
    """Steps one preset for at least ``env_steps`` env-steps; returns its record."""
    n = min(args.num_envs, env_steps)
    batch_steps = math.ceil(env_steps / n)
    venv = SphericalVectorEnv(num_envs=n, scenario=scenario, threads=args.threads)
    venv.reset(seed=args.seed + index * n)
    rng = np.random.default_rng([args.seed, index])
    actions = np.empty((n, 3), dtype=np.float32)
    nonfinite_obs = nonfinite_rewards = ended = 0
    reasons: Counter[str] = Counter()
    first_nonfinite: dict[str, Any] | None = None
    start = time.perf_counter()
    for k in range(batch_steps):
        rng.random(out=actions, dtype=np.float32)
        actions *= 2.0
        actions -= 1.0
        obs, rewards, terminated, truncated, info = venv.step(actions)
        if not (np.isfinite(obs).all() and np.isfinite(rewards).all()):
            bad_obs = int(np.count_nonzero(~np.isfinite(obs)))
            bad_rewards = int(np.count_nonzero(~np.isfinite(rewards)))
            nonfinite_obs += bad_obs
            nonfinite_rewards += bad_rewards
            if first_nonfinite is None:
                rows = np.flatnonzero(~np.isfinite(obs).all(axis=1) | ~np.isfinite(rewards))
                first_nonfinite = {"batch_step": k, "envs": rows[:10].tolist()}
        done = terminated | truncated
        if done.any():
            ended += int(np.count_nonzero(done))
            if terminated.any():
                reasons.update(info["termination"][info["_termination"]].tolist())
        now = time.perf_counter()
        if now >= clock["next_sample"]:
            clock["next_sample"] = now + args.sample_every
            done_steps = int(clock["steps_before"]) + (k + 1) * n
            samples.append({"t_s": round(now - clock["t0"], 3), "env_steps": done_steps, **memory_mib()})
    seconds = time.perf_counter() - start
    steps = batch_steps * n
    clock["steps_before"] += steps
    venv.close()
    return {
        "scenario": scenario,
        "num_envs": n,
        "env_steps": steps,
        "seconds": round(seconds, 6),
        "steps_per_s": round(steps / seconds, 1),
        "episodes_ended": ended,
        "terminations": {name: reasons.get(name, 0) for name in TERMINATION_NAMES if name},
        "nonfinite_obs": nonfinite_obs,
        "nonfinite_rewards": nonfinite_rewards,
        "first_nonfinite": first_nonfinite,
        "rss_end_mib": round(memory_mib()["rss_mib"], 2),
    }


def table(rows: list[dict[str, Any]]) -> str:
    """The per-preset summary as a fixed-width table."""
    header = ("scenario", "env-steps", "steps/s", "episodes", "terminations", "non-finite", "RSS MiB")
    lines = []
    for r in rows:
        terms = " ".join(f"{k}={v}" for k, v in r["terminations"].items() if v) or "-"
        bad = f"{r['nonfinite_obs']}/{r['nonfinite_rewards']}"
        lines.append(
            (
                r["scenario"],
                f"{r['env_steps']:,}",
                f"{r['steps_per_s']:,.0f}",
                f"{r['episodes_ended']:,}",
                terms,
                bad,
                f"{r['rss_end_mib']:.1f}",
            )
        )
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*header), fmt.format(*("-" * w for w in widths))]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(line.rstrip() for line in out)


def main(argv: list[str] | None = None) -> int:
    """Runs the soak; returns the exit code (1 when non-finite values were seen)."""
    args = parse_args(argv)
    share, extra = divmod(args.steps, len(args.scenarios))
    t0 = time.perf_counter()
    start_memory = memory_mib()
    samples: list[dict[str, float]] = [{"t_s": 0.0, "env_steps": 0, **start_memory}]
    clock = {"t0": t0, "next_sample": t0 + args.sample_every, "steps_before": 0.0}
    load_start = load_average()
    rows = []
    for index, scenario in enumerate(args.scenarios):
        steps = share + (1 if index < extra else 0)
        if steps:
            rows.append(soak_scenario(scenario, index, steps, args, samples, clock))
    wall = time.perf_counter() - t0
    end_memory = memory_mib()
    samples.append({"t_s": round(wall, 3), "env_steps": int(clock["steps_before"]), **end_memory})
    total_steps = sum(r["env_steps"] for r in rows)
    stepping = sum(r["seconds"] for r in rows)
    nonfinite = sum(r["nonfinite_obs"] + r["nonfinite_rewards"] for r in rows)
    record = {
        "command": " ".join(["scripts/soak.py", *(sys.argv[1:] if argv is None else argv)]),
        "version": __version__,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
        },
        "load_average_start": load_start,
        "load_average_end": load_average(),
        "requested_steps": args.steps,
        "env_steps": total_steps,
        "num_envs": args.num_envs,
        "threads": args.threads,
        "seed": args.seed,
        "wall_s": round(wall, 3),
        "steps_per_s": round(total_steps / max(stepping, 1e-9), 1),
        "nonfinite_values": nonfinite,
        "rss_start_mib": round(start_memory["rss_mib"], 2),
        "rss_end_mib": round(end_memory["rss_mib"], 2),
        "rss_max_sampled_mib": round(max(s["rss_mib"] for s in samples), 2),
        "rss_peak_mib": round(end_memory["peak_mib"], 2),
        "scenarios": rows,
        "samples": samples,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    print(table(rows))
    print(
        f"\n{total_steps:,} env-steps in {wall:.1f} s ({record['steps_per_s']:,.0f} steps/s while stepping), "
        f"non-finite values: {nonfinite}, RSS start/end/max/peak: {record['rss_start_mib']:.1f} / "
        f"{record['rss_end_mib']:.1f} / {record['rss_max_sampled_mib']:.1f} / "
        f"{record['rss_peak_mib']:.1f} MiB, "
        f"load average {load_start} -> {record['load_average_end']}; record: {args.out}"
    )
    return 1 if nonfinite else 0


if __name__ == "__main__":
    sys.exit(main())
