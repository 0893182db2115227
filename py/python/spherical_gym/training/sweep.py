"""Training sweeps as Ray Tune trials: seeds × hyperparameters of one recipe.

    spherical-gym sweep ppo --ray local --seeds 1,2,3 --grid learning_rate=1e-4,3e-4
    spherical-gym sweep sac --ray auto --seeds 1 --search learning_rate=loguniform:1e-4:1e-3 --samples 8
    spherical-gym sweep ppo --ray local --seeds 1,2 --timesteps 4096 --set eval_every=2048 --out sweeps/t

Each trial is one training run (:func:`spherical_gym.training.train.train`) of the recipe with the
trial's seed and parameters, owning one native vector environment whose native threads are the
trial's CPUs (``tune.with_resources``, ``--cpus-per-trial``). Every validation of the run — on the
recipe's validation split, never a leaderboard suite — is reported to Tune as
``validation_score`` (lower is better); each improvement exports the trial's best model as a
safetensors policy (:func:`spherical_gym.evaluation.export.export_policy`) into a Tune checkpoint,
of which Tune keeps the latest, i.e. the best. When the sweep ends, ``OUT`` holds:

- ``policies/<trial id>.safetensors`` (+ ``.json``, the best model's sidecar): each trial's best;
- ``sweep.csv`` and ``sweep.md``: one row per trial, ranked by its best validation score;
- ``tune/``: Tune's experiment directory (trial logs, run directories, checkpoints).

Parameter keys (``--grid``, ``--search``, ``--set``): a field of the recipe (``total_timesteps``,
``num_envs``, ``action_repeat``, ``eval_every``, ``norm_reward``, ...), ``env.KEY``,
``policy_kwargs.KEY`` or ``hyperparams.KEY``; any other bare key is a hyperparameter of the
algorithm (``learning_rate``). The seed is ``--seeds``; the validation suite is the recipe's.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import io
import json
import logging
import math
import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spherical_gym.training.config import TrainConfig, _check_env, load_config

__all__ = [
    "SweepRow",
    "apply_params",
    "parse_grid",
    "parse_search",
    "parse_seeds",
    "prepare_sweep",
    "run_sweep",
    "sweep_from_cli",
]

#: Recipe fields a sweep parameter may not set: the run's identity, the seed (``--seeds``) and the
#: validation suite (the sweep's metric; set it in the recipe).
_FIXED_FIELDS = ("name", "seed", "validation_suite", "algo")
_NESTED = ("env", "policy_kwargs", "hyperparams")
_DISTRIBUTIONS = ("uniform", "loguniform", "randint", "lograndint", "choice")
#: The metric reported to Tune (lower is better).
METRIC = "validation_score"


def _value(text: str) -> Any:
    """A parameter value: JSON when it parses (numbers, booleans, lists), else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _split(option: str, item: str) -> tuple[str, str]:
    key, sep, rest = item.partition("=")
    if not sep or not key.strip() or not rest.strip():
        raise ValueError(f"{option} {item!r}: expected KEY=VALUES (e.g. learning_rate=1e-4,3e-4)")
    return key.strip(), rest.strip()


def parse_seeds(text: str) -> list[int]:
    """``1,2,3`` or ``1-4`` (inclusive) → seeds.

    Raises:
        ValueError: empty, not integers, a seed outside [0, 2**32-1], or a repeated seed.
    """
    items: list[int] = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            low, sep, high = part.partition("-")
            items += list(range(int(low), int(high) + 1)) if sep else [int(part)]
    except ValueError:
        raise ValueError(f"--seeds {text!r}: expected integers, e.g. 1,2,3 or 1-3") from None
    if not items:
        raise ValueError(f"--seeds {text!r}: give at least one seed")
    bad = [s for s in items if not 0 <= s <= 2**32 - 1]
    if bad:
        raise ValueError(f"--seeds: seed {bad[0]} outside the allowed range [0, {2**32 - 1}]")
    if len(set(items)) != len(items):
        raise ValueError(f"--seeds {text!r}: a seed is repeated")
    return items


def parse_grid(items: list[str], option: str = "--grid") -> dict[str, list[Any]]:
    """``KEY=V1,V2`` (or ``KEY=[JSON list]``) items → key → values.

    Raises:
        ValueError: a malformed item, an empty value list, or a key given twice.
    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, rest = _split(option, item)
        parsed = _value(rest)
        values = (
            parsed
            if isinstance(parsed, list) and rest.startswith("[")
            else [_value(v.strip()) for v in rest.split(",") if v.strip()]
        )
        if not values:
            raise ValueError(f"{option} {item!r}: no values")
        if key in grid:
            raise ValueError(f"{option}: key {key!r} given twice")
        grid[key] = values
    return grid


def parse_search(items: list[str]) -> dict[str, tuple[str, list[Any]]]:
    """``KEY=DIST:ARGS`` items → key → (distribution, arguments).

    ``uniform:LOW:HIGH``, ``loguniform:LOW:HIGH`` (LOW > 0), ``randint:LOW:HIGH`` and
    ``lograndint:LOW:HIGH`` (HIGH exclusive, as in Tune), ``choice:A,B,C``.

    Raises:
        ValueError: an unknown distribution, the wrong number of bounds, LOW >= HIGH, a
            non-positive bound of a log distribution, or a key given twice.
    """
    space: dict[str, tuple[str, list[Any]]] = {}
    for item in items:
        key, rest = _split("--search", item)
        dist, _, args_text = rest.partition(":")
        if dist not in _DISTRIBUTIONS:
            raise ValueError(
                f"--search {item!r}: unknown distribution {dist!r}; allowed: {', '.join(_DISTRIBUTIONS)}"
            )
        if dist == "choice":
            args = [_value(v.strip()) for v in args_text.split(",") if v.strip()]
            if not args:
                raise ValueError(f"--search {item!r}: choice needs values, e.g. choice:64,128")
        else:
            bounds = args_text.split(":")
            try:
                args = [float(b) if dist in ("uniform", "loguniform") else int(b) for b in bounds]
            except ValueError:
                args = []
            if len(args) != 2 or not args[0] < args[1]:
                raise ValueError(f"--search {item!r}: {dist} needs LOW:HIGH numbers with LOW < HIGH")
            if dist.startswith("log") and args[0] <= 0:
                raise ValueError(f"--search {item!r}: {dist} needs LOW > 0")
        if key in space:
            raise ValueError(f"--search: key {key!r} given twice")
        space[key] = (dist, args)
    return space


def apply_params(cfg: TrainConfig, params: dict[str, Any], source: str = "sweep") -> TrainConfig:
    """A copy of ``cfg`` with the sweep parameters set (see the module docstring for the keys).

    Raises:
        ValueError: a key naming a fixed field (seed, validation suite, ...) or an unknown field,
            a value of the wrong type for a recipe field, or an invalid ``[env]`` after the change.
    """
    cfg = dataclasses.replace(
        cfg, env=dict(cfg.env), hyperparams=dict(cfg.hyperparams), policy_kwargs=dict(cfg.policy_kwargs)
    )
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    for key, value in params.items():
        head, dot, tail = key.partition(".")
        if key in _FIXED_FIELDS:
            raise ValueError(
                f"{source}: parameter {key!r} cannot be swept: the seed is --seeds, the validation suite "
                "and the algorithm are the recipe's"
            )
        if dot:
            if head not in _NESTED or not tail:
                raise ValueError(
                    f"{source}: parameter {key!r}: a dotted key is {', '.join(h + '.KEY' for h in _NESTED)}"
                )
            getattr(cfg, head)[tail] = value
        elif key in _NESTED:
            raise ValueError(f"{source}: parameter {key!r} is a table: set its keys ({key}.KEY)")
        elif key in fields:
            expected = {"int": int, "bool": bool}.get(str(fields[key].type))
            if expected is int and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
                raise ValueError(f"{source}: parameter {key!r} must be a positive integer, got {value!r}")
            if expected is bool and not isinstance(value, bool):
                raise ValueError(f"{source}: parameter {key!r} must be true or false, got {value!r}")
            setattr(cfg, key, value)
        else:
            cfg.hyperparams[key] = value
    _check_env(cfg.env, Path(source))
    return cfg


def _check_validation_suite(cfg: TrainConfig) -> None:
    from spherical_gym.evaluation.suites import VALIDATION_SUITES

    if cfg.validation_suite not in VALIDATION_SUITES:
        raise ValueError(
            f"recipe {cfg.name!r}: validation_suite {cfg.validation_suite!r} is not a validation split "
            f"({', '.join(VALIDATION_SUITES)}): a sweep selects on validation suites only"
        )


def _trial(config: dict[str, Any], base: dict[str, Any], cpus: int) -> None:
    """One Tune trial: trains the recipe with the trial's seed and parameters, reporting each
    validation, with a checkpoint holding the exported policy at each improvement."""
    import tempfile

    from ray import tune

    from spherical_gym.evaluation.export import export_policy
    from spherical_gym.training.train import train

    params = {k: v for k, v in config.items() if k != "seed"}
    cfg = apply_params(TrainConfig(**base), params)
    cfg.seed = int(config["seed"])
    cfg.env["threads"] = cpus
    run_dir = Path(tune.get_context().get_trial_dir()) / "run"
    best = math.inf

    def report(timesteps: int, score: float, rmse_deg: float, improved: bool) -> None:
        nonlocal best
        best = min(best, score)
        metrics = {
            "timesteps": timesteps,
            METRIC: score,
            "rmse_deg": rmse_deg,
            "best_validation_score": best,
        }
        if not improved:
            tune.report(metrics)
            return
        with tempfile.TemporaryDirectory() as tmp:
            export_policy(run_dir / "best_model.zip", Path(tmp) / "policy.safetensors")
            shutil.copy(run_dir / "best_model.json", Path(tmp) / "policy.json")
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))

    train(cfg, run_dir, progress=False, on_validation=report)


@dataclass
class SweepRow:
    """One trial of a sweep, as the summary table shows it."""

    trial: str
    seed: int
    params: dict[str, Any]
    best_validation_score: float
    rmse_deg: float
    timesteps_at_best: int
    validations: int
    policy: str
    status: str


def _rows(results: Any, out: Path, names: list[str]) -> list[SweepRow]:
    rows: list[SweepRow] = []
    policies = out / "policies"
    policies.mkdir(parents=True, exist_ok=True)
    for result in results:
        config = dict(result.config)
        trial = str(result.metrics.get("trial_id") or Path(result.path).name)
        params = {k: config[k] for k in names if k in config}
        df = result.metrics_dataframe
        if result.error is not None or df is None or METRIC not in df or df[METRIC].isna().all():
            reason = str(result.error).strip().splitlines()[-1] if result.error else "no validation reported"
            rows.append(SweepRow(trial, int(config["seed"]), params, math.nan, math.nan, 0, 0, "", reason))
            continue
        at = df[METRIC].astype(float).idxmin()
        policy = ""
        if result.checkpoint is not None:
            with result.checkpoint.as_directory() as ckpt:
                target = policies / f"{trial}.safetensors"
                shutil.copy(Path(ckpt) / "policy.safetensors", target)
                shutil.copy(Path(ckpt) / "policy.json", target.with_suffix(".json"))
                policy = str(target.relative_to(out))
        rows.append(
            SweepRow(
                trial,
                int(config["seed"]),
                params,
                float(df[METRIC][at]),
                float(df["rmse_deg"][at]),
                int(df["timesteps"][at]),
                int(df[METRIC].notna().sum()),
                policy,
                "ok",
            )
        )
    rows.sort(key=lambda r: (math.isnan(r.best_validation_score), r.best_validation_score, r.trial))
    return rows


def _write_summary(rows: list[SweepRow], names: list[str], out: Path, cfg: TrainConfig) -> None:
    from spherical_gym.evaluation.io import atomic_write_text

    header = ["rank", "trial", "seed", *names, METRIC, "rmse_deg", "timesteps_at_best", "validations"]
    header += ["policy", "status"]
    table = [
        [
            i + 1,
            r.trial,
            r.seed,
            *(json.dumps(r.params.get(n)) for n in names),
            f"{r.best_validation_score:.6g}",
            f"{r.rmse_deg:.6g}",
            r.timesteps_at_best,
            r.validations,
            r.policy,
            r.status,
        ]
        for i, r in enumerate(rows)
    ]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(table)
    atomic_write_text(out / "sweep.csv", buf.getvalue())
    md = [
        f"# Sweep of {cfg.name} ({cfg.algo}) on {cfg.validation_suite}\n",
        f"{len(rows)} trials, {cfg.total_timesteps} timesteps each; ranked by the best validation "
        "score (lower is better).\n",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(str(c) for c in row) + " |" for row in table),
    ]
    atomic_write_text(out / "sweep.md", "\n".join(md) + "\n")


def prepare_sweep(
    recipe: str | Path | TrainConfig,
    grid: dict[str, list[Any]],
    search: dict[str, tuple[str, list[Any]]],
    fixed: dict[str, Any],
) -> TrainConfig:
    """The recipe with the ``fixed`` parameters, once every parameter is checked (no Ray needed).

    Raises:
        ValueError: see :func:`run_sweep`.
    """
    cfg = recipe if isinstance(recipe, TrainConfig) else load_config(recipe)
    keys = [*grid, *search, *fixed]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise ValueError(
            f"sweep parameter(s) {', '.join(twice)} given in more than one of --grid/--search/--set"
        )
    cfg = apply_params(cfg, fixed, "--set")
    _check_validation_suite(cfg)
    for key, values in grid.items():
        for value in values:
            apply_params(cfg, {key: value}, "--grid")
    for key, (_dist, args) in search.items():
        apply_params(cfg, {key: args[0]}, "--search")
    return cfg


@contextlib.contextmanager
def _silent_tune() -> Iterator[None]:
    """Tune without its terminal output: the legacy output engine at verbosity 0 (the new engine
    prints its configuration box at every verbosity) and its driver-side warnings at ERROR only.
    Restores both afterwards."""
    previous = os.environ.get("RAY_AIR_NEW_OUTPUT")
    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"
    tune_logger = logging.getLogger("ray.tune")
    level = tune_logger.level
    tune_logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        tune_logger.setLevel(level)
        if previous is None:
            os.environ.pop("RAY_AIR_NEW_OUTPUT", None)
        else:
            os.environ["RAY_AIR_NEW_OUTPUT"] = previous


def run_sweep(
    recipe: str | Path | TrainConfig,
    out: Path,
    seeds: list[int],
    grid: dict[str, list[Any]] | None = None,
    search: dict[str, tuple[str, list[Any]]] | None = None,
    samples: int = 1,
    fixed: dict[str, Any] | None = None,
    cpus_per_trial: int = 1,
    search_seed: int = 0,
    progress: bool = True,
) -> list[SweepRow]:
    """Runs the sweep on the connected Ray cluster (:func:`spherical_gym.distributed.connect`).

    Trials: every combination of ``seeds`` and the ``grid`` values, each ``samples`` times with
    the ``search`` parameters drawn (Tune's random search, seeded by ``search_seed``). ``fixed``
    parameters apply to every trial. Writes the outputs listed in the module docstring and
    returns the rows, ranked.

    Raises:
        ValueError: an invalid recipe or parameter (checked before any trial starts), a recipe
            whose validation suite is not a validation split, or a key in two of grid, search
            and fixed.
    """
    from ray import tune
    from ray.tune.search.basic_variant import BasicVariantGenerator

    grid, search, fixed = grid or {}, search or {}, fixed or {}
    cfg = prepare_sweep(recipe, grid, search, fixed)
    space: dict[str, Any] = {"seed": tune.grid_search(seeds)}
    space |= {k: tune.grid_search(v) for k, v in grid.items()}
    for key, (dist, args) in search.items():
        space[key] = tune.choice(args) if dist == "choice" else getattr(tune, dist)(*args)
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    trainable = tune.with_resources(
        tune.with_parameters(_trial, base=dataclasses.asdict(cfg), cpus=cpus_per_trial),
        {"cpu": cpus_per_trial},
    )
    tuner = tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(
            num_samples=samples, search_alg=BasicVariantGenerator(random_state=search_seed)
        ),
        run_config=tune.RunConfig(
            name="tune",
            storage_path=str(out),
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
            verbose=1 if progress else 0,
        ),
    )
    with contextlib.nullcontext() if progress else _silent_tune():
        results = tuner.fit()
    names = [*grid, *search]
    rows = _rows(results, out, names)
    _write_summary(rows, names, out, cfg)
    return rows


def sweep_from_cli(args: argparse.Namespace) -> int:
    """``spherical-gym sweep``: connects to Ray, runs the sweep, prints the summary table."""
    from spherical_gym.distributed import connect

    cfg = load_config(args.config)
    if args.timesteps is not None:
        cfg.total_timesteps = args.timesteps
    fixed = {k: v[0] for k, v in parse_grid(args.set or [], "--set").items()}
    seeds = parse_seeds(args.seeds)
    grid = parse_grid(args.grid or [])
    search = parse_search(args.search or [])
    out = args.out or Path("sweeps") / cfg.name
    prepare_sweep(cfg, grid, search, fixed)  # every check before Ray starts
    connect(args.ray or None, args.ray_cpus, quiet=args.quiet)
    rows = run_sweep(
        cfg,
        out,
        seeds,
        grid,
        search,
        samples=args.samples,
        fixed=fixed,
        cpus_per_trial=args.cpus_per_trial,
        search_seed=args.search_seed,
        progress=not args.quiet,
    )
    if not args.quiet:
        print((out / "sweep.md").read_text())
    failed = [r for r in rows if r.status != "ok"]
    if failed:
        raise ValueError(
            f"{len(failed)} of {len(rows)} trials failed (see {out}/sweep.csv): "
            f"{failed[0].trial}: {failed[0].status}"
        )
    return 0
