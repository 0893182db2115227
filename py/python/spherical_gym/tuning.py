"""Gain tuning of the reference controllers with Optuna, on validation suites only.

``spherical-gym tune <controller> --suite validation-<suite> [--trials N] --out gains.json``
searches the gains of a built-in controller (and of its state estimator) with Optuna's TPE
sampler, minimizing the leaderboard score (``score-v1``: rmse/0.1° + chattering/100 s⁻¹ +
energy/1 J + 100·failure rate, averaged over the suite's episodes exactly as the leaderboard does).

- **Validation split only.** The suite must be a ``validation-*`` suite (or the tooling's ``smoke``
  suite); leaderboard suites are refused, so a leaderboard number is never tuned on.
- **Resumable.** Every finished trial is stored in an Optuna SQLite database on disk (default
  ``<out>.optuna.db`` beside the output), and the output JSON is rewritten atomically whenever a
  trial improves on the best: an interrupted tuning (Ctrl-C, a killed process) keeps its best
  result, and the same command continues the study until it holds ``--trials`` finished trials.
- **Reproducible.** The sampler is seeded (``--seed``); the base preset's own gains are the first
  trial (when inside the search space), so the result is never worse on the split than the start.

The search space (:func:`search_space`) depends on the controller's kind and the estimator:
per-axis gains are tuned as one value for all three axes, mostly on log scales.

The output is a JSON object (:func:`result_document`): the base preset, the gain ``overrides``
(usable as ``--policy 'NAME@{overrides}'``), the full spec, the best score and metrics on the split,
the trial count and the command that produced it.
"""

from __future__ import annotations

import json
import math
import shlex
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "ESTIMATOR_CHOICES",
    "MAX_TRIALS",
    "TuneSettings",
    "check_tuning_suite",
    "result_document",
    "search_space",
    "tune",
]

#: Most trials one study may be asked for.
MAX_TRIALS = 100_000
#: Estimators the tuner can put in front of a law (``auto``: Kalman for the model-based laws,
#: the rate filter for PID).
ESTIMATOR_CHOICES = ("auto", "none", "kalman", "levant", "rate_filter")


@dataclass(frozen=True)
class TuneSettings:
    """What one tuning run does (validated by :meth:`check`)."""

    controller: str
    suite: str
    out: Path
    trials: int = 100
    seed: int = 0
    threads: int = 0
    estimator: str = "auto"
    storage: Path | None = None
    progress: bool = True

    def check(self) -> TuneSettings:
        """Validates every field; returns self.

        Raises:
            ValueError: the field is named with its allowed values.
        """
        from spherical_gym import baselines

        if self.controller not in baselines.names():
            raise ValueError(
                f"invalid controller {self.controller!r}: allowed a built-in controller "
                f"({', '.join(baselines.names())})"
            )
        if (
            isinstance(self.trials, bool)
            or not isinstance(self.trials, int)
            or not 1 <= self.trials <= MAX_TRIALS
        ):
            raise ValueError(f"invalid `trials` = {self.trials!r}: allowed an integer in [1, {MAX_TRIALS}]")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise ValueError(f"invalid `seed` = {self.seed!r}: allowed an integer in [0, 4294967295]")
        if (
            isinstance(self.threads, bool)
            or not isinstance(self.threads, int)
            or not 0 <= self.threads <= 1024
        ):
            raise ValueError(f"invalid `threads` = {self.threads!r}: allowed an integer in [0, 1024]")
        if self.estimator not in ESTIMATOR_CHOICES:
            raise ValueError(
                f"invalid `estimator` = {self.estimator!r}: allowed one of {', '.join(ESTIMATOR_CHOICES)}"
            )
        if self.out.suffix != ".json":
            raise ValueError(f"invalid `out` = {str(self.out)!r}: allowed a path ending in .json")
        if self.out.is_dir():
            raise ValueError(f"invalid `out` = {str(self.out)!r}: it is a directory, give a .json file")
        check_tuning_suite(self.suite)
        return self

    @property
    def storage_path(self) -> Path:
        """The Optuna database (``<out>.optuna.db`` unless given)."""
        return self.storage if self.storage is not None else self.out.with_suffix(".optuna.db")

    @property
    def study_name(self) -> str:
        """One study per (controller, suite, estimator, seed) in a database."""
        return f"{self.controller}|{self.suite}|{self.estimator}|seed={self.seed}"


def check_tuning_suite(name: str) -> Any:
    """The suite ``name`` if it may be tuned on: a validation split or the smoke suite.

    Raises:
        ValueError: an unknown suite, a leaderboard suite (never tuned on), or a superseded one.
    """
    from spherical_gym.evaluation.suites import SUITES, VALIDATION_SUITES, check_runnable, get_suite

    suite = check_runnable(get_suite(name))
    if name in SUITES:
        raise ValueError(
            f"invalid suite {name!r}: leaderboard suites are never tuned on; use its validation split "
            f"validation-{name}"
        )
    if name not in VALIDATION_SUITES and not name.startswith("smoke-"):
        raise ValueError(
            f"invalid suite {name!r}: allowed a validation suite ({', '.join(VALIDATION_SUITES)}) "
            "or the smoke suite"
        )
    return suite


def _default_estimator(kind: str) -> str:
    return "rate_filter" if kind == "pid" else "kalman"


def search_space(kind: str, estimator: str, base: Mapping[str, Any]) -> Callable[[Any], dict[str, Any]]:
    """The search space of a controller kind with an estimator, as a function of an Optuna trial
    returning the gain overrides (a JSON-ready dict).

    Args:
        kind: ``smc``, ``aflsmc``, ``pid`` or ``ctc``.
        estimator: one of :data:`ESTIMATOR_CHOICES` but ``auto``.
        base: the base preset's full description (fixed fields such as the switching function
            are kept from it).
    """

    def sample(trial: Any) -> dict[str, Any]:
        f = trial.suggest_float
        g: dict[str, Any] = {}
        if kind in ("smc", "aflsmc"):
            g["lambda"] = f("lambda", 5.0, 200.0, log=True)
            g["k"] = f("k", 0.01, 1.5, log=True)
            g["phi"] = f("phi", 0.01, 10.0, log=True)
        if kind == "aflsmc":
            g["gamma"] = f("gamma", 1.0, 1e4, log=True)
            g["theta_max"] = f("theta_max", 0.05, 1.5, log=True)
            g["leakage"] = f("leakage", 1e-3, 100.0, log=True)
            g["dead_zone"] = f("dead_zone", 1e-4, 1.0, log=True)
            g["error_scale"] = f("error_scale", 0.005, 0.5, log=True)
            g["rate_scale"] = f("rate_scale", 0.1, 50.0, log=True)
            if base.get("supervisor", True):
                g["supervisor_scale"] = f("supervisor_scale", 0.01, 10.0, log=True)
        if kind == "pid":
            g["kp"] = f("kp", 0.5, 100.0, log=True)
            g["ki"] = f("ki", 0.5, 5000.0, log=True)
            g["kd"] = f("kd", 0.01, 3.0, log=True)
        if kind == "ctc":
            g["omega_n"] = omega = f("omega_n", 5.0, 200.0, log=True)
            g["zeta"] = zeta = f("zeta", 0.3, 3.0, log=True)
            # Ki as a share of its stability bound 2ζωn³ keeps every sample valid.
            share = f("ki_share", 0.0, 0.6)
            g["ki"] = share * 2.0 * zeta * omega**3
        if estimator == "rate_filter":
            g["rate_filter_hz"] = f("rate_filter_hz", 5.0, 500.0, log=True)
        elif estimator == "kalman":
            g["estimator"] = {
                "kind": "kalman",
                "measurement_noise_rad": 1e-4,  # only the ratios to it matter
                "accel_noise_rad_s2": f("kalman_accel_noise", 0.01, 1e4, log=True),
                "disturbance_drift_rad_s3": f("kalman_disturbance_drift", 1.0, 1e6, log=True),
                "friction": trial.suggest_categorical("kalman_friction", [True, False]),
                "delay_steps": trial.suggest_categorical("kalman_delay_steps", [0, 1]),
            }
        elif estimator == "levant":
            order = trial.suggest_categorical("levant_order", [1, 2])
            g["estimator"] = {
                "kind": "levant",
                "order": order,
                "lipschitz": f("levant_lipschitz", 1.0, 1e6, log=True),
            }
        elif estimator == "none":
            g["estimator"] = "none"
        return g

    return sample


def _base_params(kind: str, estimator: str, base: Mapping[str, Any]) -> dict[str, Any] | None:
    """The base preset as trial parameters, when its values lie in the search space."""

    def first(v: Any) -> Any:
        return v[0] if isinstance(v, list) else v

    p: dict[str, Any] = {}
    if kind in ("smc", "aflsmc"):
        p.update({"lambda": first(base["lambda"]), "k": first(base["k"]), "phi": first(base["phi"])})
    if kind == "aflsmc":
        p.update(
            gamma=first(base["gamma"]),
            theta_max=base["theta_max"],
            leakage=max(base["leakage"], 1e-3),
            dead_zone=max(first(base["dead_zone"]), 1e-4),
            error_scale=first(base["error_scale"]),
            rate_scale=first(base["rate_scale"]),
        )
        if base.get("supervisor", True):
            p["supervisor_scale"] = first(base["supervisor_scale"])
    if kind == "pid":
        p.update(kp=first(base["kp"]), ki=max(first(base["ki"]), 0.5), kd=max(first(base["kd"]), 0.01))
    if kind == "ctc":
        omega, zeta = first(base["omega_n"]), first(base["zeta"])
        p.update(omega_n=omega, zeta=zeta, ki_share=first(base["ki"]) / (2.0 * zeta * omega**3))
    if estimator == "rate_filter":
        p["rate_filter_hz"] = base["rate_filter_hz"] if base["rate_filter_hz"] > 0 else 100.0
    elif estimator == "kalman":
        p.update(
            kalman_accel_noise=50.0, kalman_disturbance_drift=1e4, kalman_friction=True, kalman_delay_steps=0
        )
    elif estimator == "levant":
        p.update(levant_order=2, levant_lipschitz=1e4)
    if any(isinstance(v, float) and not math.isfinite(v) for v in p.values()):
        return None
    return p


def _score(policy_label: str, suite: Any, rows: list[dict]) -> tuple[float, dict[str, float]]:
    from spherical_gym.evaluation.report import aggregate

    row = aggregate(policy_label, suite.name, rows)
    metrics = {
        "rmse_deg": row.rmse_deg,
        "max_err_deg": row.max_err_deg,
        "chattering": row.chattering,
        "hf_power": row.hf_power,
        "energy_j": row.energy_j,
        "saturation": row.saturation,
        "failure_rate": row.failure_rate,
    }
    return row.score, metrics


def result_document(
    settings: TuneSettings, overrides: dict[str, Any], score: float, metrics: dict[str, float], trials: int
) -> dict[str, Any]:
    """The JSON written to ``--out``."""
    from spherical_gym import _native, baselines
    from spherical_gym.evaluation.suites import get_suite

    spec = baselines.resolve_spec(settings.controller, **overrides)
    suite = get_suite(settings.suite)
    command = [
        "spherical-gym",
        "tune",
        settings.controller,
        "--suite",
        settings.suite,
        "--trials",
        str(settings.trials),
        "--seed",
        str(settings.seed),
        "--estimator",
        settings.estimator,
        "--out",
        str(settings.out),
    ]
    return {
        "schema": "spherical-gym/tuned-gains",
        "version": 1,
        "base": settings.controller,
        "suite": settings.suite,
        "suite_digest": suite.digest,
        "objective": "score-v1 (mean over the suite's episodes)",
        "validation_score": score,
        "validation_metrics": metrics,
        "trials": trials,
        "overrides": overrides,
        "spec": json.loads(spec.to_json()),
        "command": shlex.join(command),
        "package_version": _native.__version__,
    }


def tune(settings: TuneSettings) -> dict[str, Any]:
    """Runs (or continues) the study of ``settings``; returns the result document of the best trial.

    The output JSON is rewritten after every improving trial, so an interruption keeps the best
    result so far; the study itself is in ``settings.storage_path``.

    Raises:
        ValueError: invalid settings (see :meth:`TuneSettings.check`), or Optuna missing.
        KeyboardInterrupt: the run was interrupted (the best so far is on disk).
    """
    settings.check()
    try:
        import optuna
    except ImportError:
        raise ValueError(
            "tuning needs Optuna: pip install 'spherical-gym[tune]' (or pip install optuna)"
        ) from None
    from tqdm import tqdm

    from spherical_gym import baselines
    from spherical_gym.evaluation.io import atomic_write_json
    from spherical_gym.evaluation.policies import BuiltinPolicy
    from spherical_gym.evaluation.runner import evaluate_policy
    from spherical_gym.evaluation.suites import get_suite

    suite = get_suite(settings.suite)
    base_spec = json.loads(baselines.resolve_spec(settings.controller).to_json())
    kind = base_spec["kind"]
    estimator = _default_estimator(kind) if settings.estimator == "auto" else settings.estimator
    sample = search_space(kind, estimator, base_spec)

    settings.out.parent.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{settings.storage_path.resolve()}")
    study = optuna.create_study(
        study_name=settings.study_name,
        storage=storage,
        direction="minimize",
        sampler=optuna.samplers.TPESampler(seed=settings.seed, multivariate=True),
        load_if_exists=True,
    )
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not study.trials:
        start = _base_params(kind, estimator, base_spec)
        if start is not None:
            study.enqueue_trial(start, skip_if_exists=True)

    def objective(trial: Any) -> float:
        overrides = sample(trial)
        policy = BuiltinPolicy(settings.controller, overrides)
        rows = evaluate_policy(policy, suite, threads=settings.threads)
        score, metrics = _score(policy.label, suite, rows)
        trial.set_user_attr("overrides", overrides)
        trial.set_user_attr("metrics", metrics)
        return score if math.isfinite(score) else 1e9

    def write_best() -> dict[str, Any] | None:
        try:
            best = study.best_trial
        except ValueError:  # no finished trial yet
            return None
        n = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
        doc = result_document(
            settings, best.user_attrs["overrides"], best.value, best.user_attrs["metrics"], n
        )
        atomic_write_json(settings.out, doc)
        return doc

    remaining = settings.trials - len(complete)
    best_value = [min((t.value for t in complete), default=math.inf)]
    bar = tqdm(
        total=settings.trials,
        initial=len(complete),
        desc=f"tune {settings.controller} on {settings.suite}",
        unit="trial",
        disable=not settings.progress,
        file=sys.stderr,
    )
    if math.isfinite(best_value[0]):
        bar.set_postfix(best=f"{best_value[0]:.4g}")

    def callback(study: Any, trial: Any) -> None:
        bar.update(1)
        if trial.value is not None and trial.value < best_value[0]:
            best_value[0] = trial.value
            write_best()
        bar.set_postfix(best=f"{best_value[0]:.4g}")

    try:
        if remaining > 0:
            # A gain combination the controller rejects (ValueError, e.g. a Kalman gain that does not
            # converge) fails that trial only.
            study.optimize(
                objective, n_trials=remaining, callbacks=[callback], gc_after_trial=False, catch=(ValueError,)
            )
    finally:
        bar.close()
    doc = write_best()
    if doc is None:
        raise ValueError(f"no trial of study {settings.study_name!r} finished")
    return doc


def tune_from_cli(args: Any) -> int:
    """The ``spherical-gym tune`` subcommand."""
    settings = TuneSettings(
        controller=args.controller,
        suite=args.suite,
        out=Path(args.out),
        trials=args.trials,
        seed=args.seed,
        threads=args.threads,
        estimator=args.estimator,
        storage=Path(args.storage) if args.storage else None,
        progress=not args.quiet,
    )
    doc = tune(settings)
    if not args.quiet:
        m = doc["validation_metrics"]
        print(
            f"best score {doc['validation_score']:.4g} on {doc['suite']} after {doc['trials']} trials "
            f"(rmse {m['rmse_deg']:.4g}°, chattering {m['chattering']:.4g} 1/s, energy "
            f"{m['energy_j']:.4g} J, failures {m['failure_rate']:.0%})"
        )
        print(f"wrote {settings.out} (study in {settings.storage_path})")
        print(f"evaluate: --policy '{doc['base']}@{json.dumps(doc['overrides'], separators=(',', ':'))}'")
    return 0
