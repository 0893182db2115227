"""The ``spherical-gym`` command line: suites, leaderboard, evaluate, plot, bench, train."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["build_parser", "main"]

DEFAULT_POLICIES = ("smc", "smc_sat", "smc_tanh", "smc_integral", "aflsmc", "pid", "ctc")

_POLICY_HELP = (
    "a built-in controller (NAME or NAME@{json gains}), a stable-baselines3 model (PATH.zip or ALGO:PATH; "
    "loading a model file can execute code from it: only load files you trust), or module:callable"
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="spherical-gym", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("suites", help="list the evaluation suites and their episodes")
    p.add_argument("--all", action="store_true", help="include the validation and smoke suites")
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
            "--out", type=Path, default=Path("results"), help="output directory (default: results)"
        )
        p.add_argument("--threads", type=int, default=0, help="worker threads (0 = all cores)")
        p.add_argument("--no-figures", action="store_true", help="skip traces and figures")
        p.add_argument("--quiet", action="store_true", help="no progress bar, print only errors")

    p = sub.add_parser("plot", help="redraw the figures from a results directory")
    p.add_argument("--out", type=Path, default=Path("results"), help="results directory (default: results)")

    p = sub.add_parser("bench", help="run the performance benchmarks and write a JSON report")
    p.add_argument("--out", type=Path, default=Path("results/bench.json"))
    p.add_argument("--quick", action="store_true", help="fewer sizes and repeats (for smoke tests)")

    p = sub.add_parser("train", help="train an agent from a config in training/configs")
    p.add_argument("config", help="path of a training config (YAML or JSON) or its name in training/configs")
    p.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<config name>)")
    p.add_argument("--timesteps", type=int, default=None, help="override the config's total timesteps")
    p.add_argument("--seed", type=int, default=None, help="override the config's seed")
    p.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    p.add_argument("--quiet", action="store_true")
    return parser


def _cmd_suites(args: argparse.Namespace) -> int:
    from spherical_gym.evaluation.suites import get_suite, suite_names

    names = suite_names(include_hidden=args.all)
    if args.json:
        print(
            json.dumps(
                {n: {**get_suite(n).definition(), "digest": get_suite(n).digest} for n in names}, indent=2
            )
        )
        return 0
    for name in names:
        suite = get_suite(name)
        print(
            f"{suite.name}  ({len(suite.episodes)} episodes, {suite.horizon_steps} steps at "
            f"{1 / suite.dt_s:.0f} Hz, digest {suite.digest})"
        )
        print(f"    {suite.description}")
        for (scenario, trajectory), eps in suite.groups().items():
            seeds = [e.seed for e in eps]
            print(
                f"    - scenario {scenario:<9} trajectory {trajectory:<10} "
                f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})"
            )
    return 0


def _cmd_evaluate(args: argparse.Namespace, leaderboard: bool) -> int:
    from spherical_gym.evaluation.leaderboard import resolve_suites, run_leaderboard
    from spherical_gym.evaluation.policies import resolve_policy

    specs = (args.policy or list(DEFAULT_POLICIES)) if leaderboard else [args.policy]
    suites = resolve_suites(args.suite)
    policies = [resolve_policy(s) for s in specs]
    _, _rows, evaluated = run_leaderboard(
        policies, suites, args.out, threads=args.threads, progress=not args.quiet, figures=not args.no_figures
    )
    if not args.quiet:
        print((args.out / "leaderboard.md").read_text())
        cached = len(policies) * len(suites) - len(evaluated)
        figures = ", figures/" if not args.no_figures else ""
        print(
            f"wrote {args.out}/leaderboard.md, results.json, results.csv{figures} "
            f"({len(evaluated)} runs evaluated, {cached} cached)"
        )
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from spherical_gym.evaluation.leaderboard import _load_traces, draw_figures, load_results

    if not (args.out / "results.json").exists():
        raise ValueError(f"no results.json in {args.out}")
    paths = draw_figures(load_results(args.out), _load_traces(args.out), args.out)
    for p in paths:
        print(p)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from spherical_gym.bench import run_benchmarks

    run_benchmarks(args.out, quick=args.quick)
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    # The recipes are the repository's training/ package, not part of the installed wheel.
    if (Path.cwd() / "training" / "train.py").is_file() and str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))
    try:
        from training.train import train_from_cli
    except ImportError:
        raise ValueError(
            "the training recipes live in the repository's training/ package: "
            "run from the repository root (python -m training.train)"
        ) from None
    return train_from_cli(args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status (2 on a usage or input error)."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "suites":
            return _cmd_suites(args)
        if args.command in ("leaderboard", "evaluate"):
            return _cmd_evaluate(args, leaderboard=args.command == "leaderboard")
        if args.command == "plot":
            return _cmd_plot(args)
        if args.command == "bench":
            return _cmd_bench(args)
        if args.command == "train":
            return _cmd_train(args)
    except (ValueError, TypeError, FileNotFoundError) as err:
        print(f"spherical-gym {args.command}: error: {err}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":
    sys.exit(main())
