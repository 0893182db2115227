"""The ``spherical-gym`` command line: suites, leaderboard, evaluate, export, plot, bench, train, sweep, tune.

Every failure is one line on stderr and a non-zero exit status: 2 for a usage or input error
(argument, suite, policy, model, sidecar, statistics, output directory), 130 when interrupted
(Ctrl-C), 141 when stdout is a closed pipe (``spherical-gym suites | head -1``, quietly). Any
other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

__all__ = ["build_parser", "main"]

#: Most worker threads (the native pools' limit).
MAX_THREADS = 1024
#: Largest training seed (NumPy's legacy seeding, which stable-baselines3 uses, takes 32 bits).
MAX_SEED = 2**32 - 1

DEFAULT_POLICIES = ("smc", "smc_sat", "smc_tanh", "smc_integral", "aflsmc", "pid", "ctc")

_POLICY_HELP = (
    "a built-in controller (NAME or NAME@{json gains}), a policy file (PATH.safetensors, see `export`), "
    "a stable-baselines3 model (PATH.zip or ALGO:PATH; refused without --trust-pickle), or module:callable"
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``PROG: error: MESSAGE (see --help)``)."""

    def error(self, message: str) -> NoReturn:
        """Prints the one-line error and exits with status 2."""
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _int_in(low: int, high: int, meaning: str = "") -> Callable[[str], int]:
    """An argparse type: an integer in [low, high]; the error names the range."""
    allowed = f"an integer in [{low}, {high}]{meaning}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid value {text!r}: allowed {allowed}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"invalid value {value}: allowed {allowed}")
        return value

    return parse


def _out_dir(text: str) -> Path:
    """An argparse type: an output directory (new or existing), not an existing file."""
    path = Path(text)
    if not text:
        raise argparse.ArgumentTypeError("empty path: give an output directory")
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is an existing file, not a directory")
    return path


def _add_ray_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """``--ray [ADDRESS|local]`` and ``--ray-cpus N`` (docs/scaling.md)."""
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS|local",
        help=f"run on a Ray cluster ({what}): 'local' starts one on this machine, 'auto' joins the one "
        "of `ray start`, HOST:PORT or ray://HOST:PORT a remote one; without a value, RAY_ADDRESS or a "
        "running local cluster, else a new one (needs the ray extra)",
    )
    p.add_argument(
        "--ray-cpus",
        type=_int_in(1, MAX_THREADS),
        default=None,
        help=f"CPUs of a new local Ray cluster, 1 to {MAX_THREADS} (default: all cores)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = _Parser(prog="spherical-gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("suites", help="list the evaluation suites and their episodes")
    p.add_argument(
        "--all",
        action="store_true",
        help="include the validation and smoke suites and the superseded suites of older physics versions",
    )
    p.add_argument("--json", action="store_true", help="print the full definitions as JSON")

    for name, help_text in (
        ("leaderboard", "evaluate policies on suites and write the ranked leaderboard"),
        ("evaluate", "evaluate one policy on suites"),
    ):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("--suite", default="all", help="suite name, comma-separated names, or 'all' (default)")
        if name == "leaderboard":
            p.add_argument("--policy", action="append", default=None, help=_POLICY_HELP + "; repeatable")
        else:
            p.add_argument("--policy", required=True, help=_POLICY_HELP)
        p.add_argument(
            "--out", type=_out_dir, default=Path("results"), help="output directory (default: results)"
        )
        p.add_argument(
            "--threads",
            type=_int_in(0, MAX_THREADS, " (0 = all cores)"),
            default=0,
            help=f"worker threads, 0 to {MAX_THREADS} (0 = all cores)",
        )
        p.add_argument("--no-figures", action="store_true", help="skip traces and figures")
        p.add_argument(
            "--no-normalization",
            action="store_true",
            help="evaluate stable-baselines3 models on raw observations, without their VecNormalize "
            "statistics (by default missing statistics are an error; a policy file's normalization is "
            "part of the file)",
        )
        p.add_argument(
            "--trust-pickle",
            action="store_true",
            help="allow stable-baselines3 .zip models and their .pkl statistics: loading them unpickles "
            "objects, which can execute code from the file (a warning names each file loaded); "
            "without it they are refused: export them to .safetensors on a trusted machine instead",
        )
        p.add_argument(
            "--quiet", action="store_true", help="no progress bar or table; print only errors and notices"
        )
        _add_ray_arguments(
            p,
            "each (policy, suite, episode group) unit is a Ray task; --threads is "
            "the CPUs of each unit (default 1)",
        )

    p = sub.add_parser(
        "export",
        help="write a stable-baselines3 model as a safetensors policy file (run where the model is trusted)",
        description="Loads MODEL (PATH.zip or ALGO:PATH, with its *_vecnormalize.pkl and .json sidecar "
        "beside it) with stable-baselines3, which unpickles it: run it only on models you trust. Writes "
        "the deterministic actor's weights, the VecNormalize statistics and how to act with them as a "
        "safetensors file, checked to act as the model's predict(deterministic=True) does.",
    )
    p.add_argument("model", help="the stable-baselines3 model (PATH.zip or ALGO:PATH)")
    p.add_argument(
        "--out", type=Path, default=None, help="the policy file to write (default: MODEL with .safetensors)"
    )
    p.add_argument(
        "--no-normalization",
        action="store_true",
        help="export without the VecNormalize statistics (a model trained without them)",
    )

    p = sub.add_parser(
        "plot", help="redraw the figures and the leaderboard page (index.html) from a results directory"
    )
    p.add_argument(
        "--out", type=_out_dir, default=Path("results"), help="results directory (default: results)"
    )

    p = sub.add_parser("bench", help="run the performance benchmarks and write a JSON report")
    p.add_argument("--out", type=Path, default=Path("results/bench.json"))
    p.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for smoke tests)")

    from spherical_gym.training.config import recipe_names

    p = sub.add_parser("train", help="train a stable-baselines3 agent from a recipe")
    p.add_argument(
        "config",
        help=f"a shipped recipe's name ({', '.join(recipe_names())}) or the path of a recipe TOML file",
    )
    p.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<config name>)")
    p.add_argument(
        "--timesteps",
        type=_int_in(1, 10**12),
        default=None,
        help="override the config's total timesteps",
    )
    p.add_argument(
        "--seed",
        type=_int_in(0, MAX_SEED),
        default=None,
        help=f"override the config's seed (0 to {MAX_SEED})",
    )
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser(
        "sweep",
        help="train a recipe over seeds and hyperparameters as Ray Tune trials (validation split only)",
    )
    p.add_argument(
        "config",
        help=f"a shipped recipe's name ({', '.join(recipe_names())}) or the path of a recipe TOML file",
    )
    p.add_argument("--seeds", default="0", help="trial seeds: 1,2,3 or 1-3 (default 0)")
    p.add_argument(
        "--grid",
        action="append",
        metavar="KEY=V1,V2",
        help="grid-searched parameter (every value is tried; KEY=[JSON list] for list values); repeatable",
    )
    p.add_argument(
        "--search",
        action="append",
        metavar="KEY=DIST:ARGS",
        help="randomly searched parameter: uniform:LO:HI, loguniform:LO:HI, randint:LO:HI, "
        "lograndint:LO:HI, choice:A,B; repeatable (with --samples)",
    )
    p.add_argument(
        "--samples",
        type=_int_in(1, 10_000),
        default=1,
        help="draws of the --search parameters per grid point, 1 to 10000 (default 1)",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="a parameter fixed for every trial")
    p.add_argument(
        "--timesteps", type=_int_in(1, 10**12), default=None, help="override the recipe's total timesteps"
    )
    p.add_argument(
        "--cpus-per-trial",
        type=_int_in(1, MAX_THREADS),
        default=1,
        help=f"CPUs each trial holds (its native env's threads), 1 to {MAX_THREADS} (default 1)",
    )
    p.add_argument(
        "--search-seed", type=_int_in(0, MAX_SEED), default=0, help="seed of the random search (default 0)"
    )
    p.add_argument(
        "--out", type=_out_dir, default=None, help="sweep directory (default: sweeps/<config name>)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress or table")
    _add_ray_arguments(p, "each trial is a Ray Tune trial")

    from spherical_gym.tuning import ESTIMATOR_CHOICES, MAX_TRIALS

    p = sub.add_parser("tune", help="tune a reference controller's gains with Optuna on a validation suite")
    p.add_argument("controller", help="a built-in controller preset (its gains are the first trial)")
    p.add_argument("--suite", required=True, help="a validation suite, e.g. validation-noisy-v4")
    p.add_argument(
        "--trials",
        type=_int_in(1, MAX_TRIALS),
        default=100,
        help=f"finished trials the study should hold, 1 to {MAX_TRIALS} (default 100; a rerun continues)",
    )
    p.add_argument(
        "--out", required=True, help="the result JSON (the best gains, rewritten on each improvement)"
    )
    p.add_argument("--storage", default=None, help="the Optuna SQLite database (default: <out>.optuna.db)")
    p.add_argument("--seed", type=_int_in(0, MAX_SEED), default=0, help="sampler seed (default 0)")
    p.add_argument(
        "--estimator",
        choices=ESTIMATOR_CHOICES,
        default="auto",
        help="estimator searched with the gains (auto: kalman, rate_filter for pid)",
    )
    p.add_argument(
        "--threads",
        type=_int_in(0, MAX_THREADS, " (0 = all cores)"),
        default=0,
        help=f"worker threads, 0 to {MAX_THREADS} (0 = all cores)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    return parser


def _cmd_suites(args: argparse.Namespace) -> int:
    from spherical_gym.evaluation.suites import get_suite, suite_names

    names = suite_names(include_hidden=args.all, include_superseded=args.all)
    if args.json:
        print(
            json.dumps(
                {
                    n: {
                        **get_suite(n).definition(),
                        "physics_version": get_suite(n).physics_version,
                        "superseded_by": get_suite(n).superseded_by,
                        "digest": get_suite(n).digest,
                    }
                    for n in names
                },
                indent=2,
            )
        )
        return 0
    for name in names:
        suite = get_suite(name)
        status = f", superseded by {suite.superseded_by}" if suite.superseded_by else ""
        print(
            f"{suite.name}  ({len(suite.episodes)} episodes, {suite.horizon_steps} steps at "
            f"{1 / suite.dt_s:.0f} Hz, physics v{suite.physics_version}, digest {suite.digest}{status})"
        )
        print(f"    {suite.description}")
        for (scenario, trajectory), eps in suite.groups().items():
            seeds = [e.seed for e in eps]
            print(
                f"    - scenario {scenario:<9} trajectory {trajectory:<10} "
                f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})"
            )
    return 0


def _notice(args: argparse.Namespace, message: str) -> None:
    print(f"spherical-gym {args.command}: note: {message}", file=sys.stderr)


def _cmd_evaluate(args: argparse.Namespace, leaderboard: bool) -> int:
    from spherical_gym.evaluation.leaderboard import resolve_suites, run_leaderboard
    from spherical_gym.evaluation.policies import Policy, resolve_policy

    specs = (args.policy or list(DEFAULT_POLICIES)) if leaderboard else [args.policy]
    suites = resolve_suites(args.suite)
    names = [s.name for s in suites]
    for name in dict.fromkeys(n for n in names if names.count(n) > 1):
        _notice(args, f"suite {name} given {names.count(name)} times: evaluated once")
    suites = list({s.name: s for s in suites}.values())
    # Duplicates are told by identity: `smc` and `smc@{}` are one policy.
    by_id: dict[str, tuple[Policy, list[str]]] = {}

    def warn(path: Path) -> None:
        print(
            f"spherical-gym {args.command}: warning: unpickling {str(path)!r} (--trust-pickle): "
            "it can execute code from the file",
            file=sys.stderr,
            flush=True,
        )

    for spec in specs:
        policy = resolve_policy(
            spec, normalization=not args.no_normalization, trust_pickle=args.trust_pickle, on_unpickle=warn
        )
        by_id.setdefault(policy.id, (policy, []))[1].append(spec)
    for given in (given for _, given in by_id.values() if len(given) > 1):
        spellings = list(dict.fromkeys(given))
        also = f" (as {', '.join(spellings)})" if len(spellings) > 1 else ""
        _notice(args, f"policy {given[0]} given {len(given)} times{also}: evaluated once")
    policies = [policy for policy, _ in by_id.values()]
    evaluate = None
    if args.ray is not None:
        from spherical_gym.distributed import RayEvaluator, connect

        evaluate = RayEvaluator(threads=args.threads)
        connect(args.ray or None, args.ray_cpus, quiet=args.quiet)
    elif args.ray_cpus is not None:
        raise ValueError("--ray-cpus sets the size of a local Ray cluster: give it with --ray local")
    _, _rows, evaluated = run_leaderboard(
        policies,
        suites,
        args.out,
        threads=args.threads,
        progress=not args.quiet,
        figures=not args.no_figures,
        evaluate=evaluate,
    )
    if not args.quiet:
        print((args.out / "leaderboard.md").read_text())
        cached = len(policies) * len(suites) - len(evaluated)
        figures = ", figures/" if not args.no_figures else ""
        print(
            f"wrote {args.out}/leaderboard.md, results.json, results.csv, index.html{figures} "
            f"({len(evaluated)} runs evaluated, {cached} cached)"
        )
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from spherical_gym.evaluation.export import export_policy

    path = export_policy(args.model, args.out, normalization=not args.no_normalization)
    print(path)
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from spherical_gym.evaluation.leaderboard import _load_traces, draw_figures, load_results, locked
    from spherical_gym.evaluation.page import write_page

    if not (args.out / "results.json").is_file():
        raise ValueError(f"no results.json in {args.out}")
    with locked(args.out):
        doc = load_results(args.out)
        paths = draw_figures(doc, _load_traces(args.out), args.out)
        paths += write_page(doc, args.out)
    for p in paths:
        print(p)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from spherical_gym.bench import run_benchmarks

    run_benchmarks(args.out, quick=args.quick)
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from spherical_gym.training.train import train_from_cli

    return train_from_cli(args)


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "suites":
        return _cmd_suites(args)
    if args.command in ("leaderboard", "evaluate"):
        return _cmd_evaluate(args, leaderboard=args.command == "leaderboard")
    if args.command == "export":
        return _cmd_export(args)
    if args.command == "plot":
        return _cmd_plot(args)
    if args.command == "bench":
        return _cmd_bench(args)
    if args.command == "train":
        return _cmd_train(args)
    if args.command == "sweep":
        from spherical_gym.training.sweep import sweep_from_cli

        return sweep_from_cli(args)
    if args.command == "tune":
        from spherical_gym.tuning import tune_from_cli

        return tune_from_cli(args)
    raise AssertionError(f"unhandled command {args.command!r}")


def _stdout_to_devnull() -> None:
    """After a broken pipe: points stdout at /dev/null so that the flush at exit cannot fail
    again (the Python documentation's recipe for SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout without a descriptor (captured in tests)
        pass


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status.

    0 on success, 2 on a usage or input error (one line on stderr), 130 on Ctrl-C, 141 when
    stdout is a closed pipe. Unexpected exceptions (bugs) propagate with their traceback.
    """
    args = build_parser().parse_args(argv)
    try:
        try:
            status = _dispatch(args)
            sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
            return status
        except BrokenPipeError:
            _stdout_to_devnull()
            return 141
    except KeyboardInterrupt:
        print(f"spherical-gym {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, TypeError, OSError) as err:
        # OSError: the environment refused (permissions, disk full, a path component is a file).
        print(f"spherical-gym {args.command}: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
