"""The paper-claims tables of docs/controllers.md: AFLSMC against sign SMC and boundary-layer SMC on
the current (v4) leaderboard suites and on scenarios outside them (other encoders, a heavy payload, a
faster disturbance spectrum).

Run: ``PYTHONPATH=py/python python scripts/paper_claims.py [--threads 2]`` (about 10 s on the 2-core machine).

Per suite or scenario the three controllers are: sign SMC (``smc``), boundary-layer SMC and AFLSMC,
each the preset meant for that sensor class (``smc_sat``/``aflsmc`` on clean sensors, the presets
tuned on the validation split of ``noisy``/``stress`` otherwise; the scenarios outside the suites
use the ``@noisy`` presets, tuned on ``validation-noisy-v2`` under physics v2, unchanged). Claims and
their measures:

- oscillation: chattering of ``smc`` / chattering of AFLSMC (claim: ≥ 10);
- precision: rmse of AFLSMC / rmse of boundary-layer SMC (claim: ≤ 1);
- disturbance rejection: max |e| after the first second (disturbance events fall at 1–4 s; the
  reaching transient is excluded), AFLSMC / boundary-layer SMC (claim: ≤ 1);
- energy: energy of AFLSMC / energy of ``smc`` (claim: < 1);
- error: rmse of AFLSMC / rmse of ``smc`` (claim: ≤ 1).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from spherical_gym import baselines
from spherical_gym.config import make_config
from spherical_gym.evaluation.suites import SUITES

#: (label, base scenario, configuration overrides) of the scenarios outside the suites.
OFF_SUITE = (
    (
        "14-bit encoder, no noise",
        "disturbed",
        {
            "scenario": {
                "sensor": {"encoder_resolution_rad": 2 * math.pi / 2**14, "velocity": "finite_difference"}
            }
        },
    ),
    (
        "20-bit encoder, 3 µrad noise",
        "disturbed",
        {
            "scenario": {
                "sensor": {
                    "encoder_resolution_rad": 2 * math.pi / 2**20,
                    "angle_noise_rad": [3e-6, 3e-6],
                    "velocity": "finite_difference",
                }
            }
        },
    ),
    (
        "noisy + 1.5–2× payload inertia",
        "noisy",
        {"scenario": {"inertia_scale": [[1.5, 2.0]] * 3}},
    ),
    (
        "noisy + 5–20 Hz disturbance",
        "noisy",
        {"scenario": {"disturbance": {"sine_frequency_hz": [5.0, 20.0]}}},
    ),
)


def _metrics(policy: str, config, seeds: list[int], threads: int) -> dict[str, float]:
    rows = baselines.evaluate(policy, config, seeds, threads=threads)
    out = {k: float(np.mean([r["metrics"][k] for r in rows])) for k in ("rmse_deg", "chattering", "energy_j")}
    out["failed"] = float(np.mean([r["metrics"]["failed"] for r in rows]))
    worst = []
    for seed in seeds:
        _, tr = baselines.evaluate_trace(policy, config, seed)
        t, q, qd = np.asarray(tr["t"]), np.asarray(tr["q"]), np.asarray(tr["q_d"])
        e = np.angle(np.exp(1j * (q - qd)))  # wrapped error
        worst.append(np.degrees(np.abs(e[t > 1.0]).max()))
    out["max_err_after_1s_deg"] = float(np.mean(worst))
    return out


def _row(label: str, m: dict[str, dict[str, float]], sat: str, afl: str) -> str:
    s, b, a = m["smc"], m[sat], m[afl]
    return (
        f"| {label} | {afl} vs {sat} | {s['chattering'] / a['chattering']:.0f}× ({a['chattering']:.3g} vs "
        f"{s['chattering']:.0f} 1/s) | {a['rmse_deg'] / b['rmse_deg']:.2f} ({a['rmse_deg']:.3g}° vs "
        f"{b['rmse_deg']:.3g}°) | {a['max_err_after_1s_deg'] / b['max_err_after_1s_deg']:.2f} "
        f"({a['max_err_after_1s_deg']:.3g}° vs {b['max_err_after_1s_deg']:.3g}°) | "
        f"{a['energy_j'] / s['energy_j']:.2f} ({a['energy_j']:.3g} vs {s['energy_j']:.3g} J) | "
        f"{a['rmse_deg'] / s['rmse_deg']:.2f} ({a['rmse_deg']:.3g}° vs {s['rmse_deg']:.3g}°) | "
        f"{max(x['failed'] for x in (s, b, a)):.0%} |"
    )


def main() -> None:
    """Prints both tables."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--threads", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=16, help="episodes per scenario outside the suites")
    args = parser.parse_args()
    header = (
        "| {0} | AFLSMC vs boundary layer | oscillation: smc/AFLSMC chattering (≥ 10) | precision: rmse "
        "AFLSMC/BL (≤ 1) | disturbance rejection: max err after 1 s AFLSMC/BL (≤ 1) | energy AFLSMC/smc "
        "(< 1) | error: rmse AFLSMC/smc (≤ 1) | failures |\n|---|---|---|---|---|---|---|---|"
    )
    print(header.format("suite"))
    for name, suite in SUITES.items():
        scenario = name.split("-")[0]
        sat, afl = (
            ("smc_sat", "aflsmc")
            if scenario in ("nominal", "uncertain", "disturbed")
            else (
                f"smc_sat@{scenario}",
                f"aflsmc@{scenario}",
            )
        )
        sums: dict[str, list[dict[str, float]]] = {p: [] for p in ("smc", sat, afl)}
        weights = []
        for (scen, traj), eps in suite.groups().items():
            config = make_config(scen, trajectory=traj, horizon=suite.horizon_steps, dt=suite.dt_s)
            for p in sums:
                sums[p].append(_metrics(p, config, [e.seed for e in eps], args.threads))
            weights.append(len(eps))
        m = {
            p: {k: float(np.average([g[k] for g in v], weights=weights)) for k in v[0]}
            for p, v in sums.items()
        }
        print(_row(name, m, sat, afl))
    print()
    print(header.format("scenario (outside the suites)"))
    seeds = list(range(700_000, 700_000 + args.seeds))
    for label, base, overrides in OFF_SUITE:
        config = make_config(base, overrides=overrides)
        sat, afl = "smc_sat@noisy", "aflsmc@noisy"
        m = {p: _metrics(p, config, seeds, args.threads) for p in ("smc", sat, afl)}
        print(_row(label, m, sat, afl))


if __name__ == "__main__":
    main()
