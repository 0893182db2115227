"""The leaderboard job: evaluate policies on suites, cache results, write tables and figures.

Outputs under ``out`` (each written atomically):

- ``results.json`` — schema ``spherical-gym/results`` version 1: package version, git commit,
  suite definitions with digests, policy descriptions, per-episode metrics of every run;
- ``results.csv`` — one row per (policy, suite, episode);
- ``leaderboard.md`` — one row per policy and suite, ranked by the composite score;
- ``traces.npz`` and ``figures/*.png`` — tracking, torque, metric bars, error distributions;
- ``index.html`` and ``policies/*.html`` — the leaderboard page (:mod:`.page`), static, sortable.

A run (policy, suite) already in ``results.json`` with the same policy identity and suite digest
is reused, so adding a policy ranks it without re-running the others; a ``module:callable``
policy, whose identity cannot cover the files it reads, is evaluated again every time.

Several runs may share one ``out``: each evaluates what it does not find cached, then, holding a
lock on ``out`` (the file ``.leaderboard.lock``), re-reads ``results.json`` and writes the union of
the rows on disk and its own (its own replace those of the same policy and suite). A row whose
suite digest differs from the suite's current definition is dropped, and so are the traces and
figures of rows that are gone or replaced, so nothing shown belongs to a row that is not there.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import io
import subprocess
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock, Timeout

from .io import atomic_write, atomic_write_json, atomic_write_text, read_json
from .plots import plot_error_distributions, plot_metric_bars, plot_torques, plot_tracking
from .policies import Policy
from .report import LeaderboardRow, aggregate, episodes_csv, leaderboard_markdown, rank_rows
from .runner import evaluate_policy, record_trace
from .suites import Suite, check_runnable, get_suite

__all__ = [
    "LOCK_NAME",
    "SCHEMA",
    "SCHEMA_VERSION",
    "draw_figures",
    "load_results",
    "locked",
    "run_leaderboard",
    "write_outputs",
]

SCHEMA = "spherical-gym/results"
SCHEMA_VERSION = 1

#: The lock file in an output directory, held while its results are read, merged and written.
LOCK_NAME = ".leaderboard.lock"
#: How long a run waits for another one to finish writing the same output directory.
LOCK_TIMEOUT_S = 600.0

#: Figure names this module writes into ``figures/`` (only these are ever removed there).
_FIGURE_PATTERNS = ("metrics.png", "rmse_distribution.png", "tracking_*.png", "torque_*.png")


def _git_commit() -> str:
    try:
        root = Path(__file__).resolve().parents[4]
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5
        )
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("spherical-gym")
    except PackageNotFoundError:
        return "unknown"


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"output directory `out` = {str(out)!r} is an existing file, not a directory")


@contextlib.contextmanager
def locked(out: Path, timeout_s: float = LOCK_TIMEOUT_S) -> Iterator[None]:
    """Holds the lock on the output directory ``out`` (created if needed).

    Raises:
        ValueError: ``out`` is a file, or another run held the lock for ``timeout_s``.
    """
    _check_out_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(out / LOCK_NAME), timeout=timeout_s)
    try:
        lock.acquire()
    except Timeout:
        raise ValueError(
            f"another run has held the lock on {str(out)!r} ({LOCK_NAME}) for {timeout_s:g} s; "
            "wait for it to finish or choose another output directory"
        ) from None
    try:
        yield
    finally:
        lock.release()


def load_results(out: Path) -> dict[str, Any]:
    """The results document in ``out`` (an empty one if none exists).

    Raises:
        ValueError: the file exists but is not a results document of this schema.
    """
    path = out / "results.json"
    if not path.exists():
        return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "suites": {}, "policies": {}, "runs": []}
    doc = read_json(path)
    if (
        not isinstance(doc, dict)
        or doc.get("schema") != SCHEMA
        or doc.get("schema_version") != SCHEMA_VERSION
    ):
        raise ValueError(f"{path} is not a {SCHEMA} v{SCHEMA_VERSION} results file")
    return doc


def _rows(doc: dict[str, Any]) -> list[LeaderboardRow]:
    labels = {pid: p["label"] for pid, p in doc["policies"].items()}
    return rank_rows([aggregate(labels[r["policy"]], r["suite"], r["episodes"]) for r in doc["runs"]])


def _load_traces(out: Path) -> dict[str, dict[str, np.ndarray]]:
    path = out / "traces.npz"
    if not path.exists():
        return {}
    traces: dict[str, dict[str, np.ndarray]] = {}
    try:
        with np.load(path) as data:
            for key in data.files:
                run, _, field = key.rpartition("/")
                traces.setdefault(run, {})[field] = data[key]
    except (ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path} is not a readable traces file ({err}): delete it and run again") from None
    return traces


def _save_traces(out: Path, traces: dict[str, dict[str, np.ndarray]]) -> None:
    flat = {f"{run}/{field}": arr for run, fields in traces.items() for field, arr in fields.items()}
    buf = io.BytesIO()
    np.savez_compressed(buf, **flat)
    atomic_write(out / "traces.npz", lambda fh: fh.write(buf.getvalue()), mode="wb")


def _figure_plan(
    doc: dict[str, Any], traces: dict[str, dict[str, np.ndarray]], out: Path
) -> list[tuple[Path, Callable[[], None]]]:
    """Every figure of a results document: (path, function that draws it)."""
    figures = out / "figures"
    labels = {pid: p["label"] for pid, p in doc["policies"].items()}
    plan: list[tuple[Path, Callable[[], None]]] = []
    rows = _rows(doc)
    if rows:
        per_run = {(r["suite"], labels[r["policy"]]): r["episodes"] for r in doc["runs"]}
        plan.append((figures / "metrics.png", lambda: plot_metric_bars(rows, figures / "metrics.png")))
        plan.append(
            (
                figures / "rmse_distribution.png",
                lambda: plot_error_distributions(per_run, figures / "rmse_distribution.png"),
            )
        )
    suites = list(dict.fromkeys(r["suite"] for r in doc["runs"]))
    # Tracking: one episode per policy, on the disturbed suite when it was run (the paper's case).
    tracking_suite: dict[str, str] = {}
    for run in doc["runs"]:
        if f"{run['policy']}|{run['suite']}" in traces:
            current = tracking_suite.get(run["policy"])
            if current is None or (
                run["suite"].startswith("disturbed") and not current.startswith("disturbed")
            ):
                tracking_suite[run["policy"]] = run["suite"]
    for policy, suite in tracking_suite.items():
        label = labels[policy]
        ep = doc["suites"][suite]["definition"]["episodes"][0]
        path = figures / f"tracking_{_slug(label)}.png"
        title = f"{label} on {suite} ({ep['scenario']}, {ep['trajectory']}, seed {ep['seed']})"
        trace = traces[f"{policy}|{suite}"]
        plan.append((path, lambda trace=trace, title=title, path=path: plot_tracking(trace, title, path)))
    for suite in suites:
        suite_traces = {
            labels[run["policy"]]: traces[f"{run['policy']}|{suite}"]
            for run in doc["runs"]
            if run["suite"] == suite and f"{run['policy']}|{suite}" in traces
        }
        if suite_traces:
            path = figures / f"torque_{suite}.png"
            title = f"Applied torque on {suite} (first episode)"
            plan.append((path, lambda st=suite_traces, title=title, path=path: plot_torques(st, title, path)))
    return plan


def _prune_figures(out: Path, keep: set[Path]) -> list[Path]:
    """Removes this module's figures in ``out/figures`` that are not in ``keep``; returns them."""
    removed = []
    figures = out / "figures"
    for pattern in _FIGURE_PATTERNS:
        for path in figures.glob(pattern):
            if path not in keep and path.is_file():
                path.unlink(missing_ok=True)
                removed.append(path)
    return removed


def draw_figures(doc: dict[str, Any], traces: dict[str, dict[str, np.ndarray]], out: Path) -> list[Path]:
    """Draws every figure of a results document into ``out/figures``; returns the paths.

    Figures of earlier runs that no longer belong to a row of ``doc`` (a policy or suite that is
    gone, a trace that was dropped) are removed. Call it holding :func:`locked` when other runs
    may write ``out``.
    """
    plan = _figure_plan(doc, traces, out)
    for _, draw in plan:
        draw()
    written = [path for path, _ in plan]
    _prune_figures(out, set(written))
    return written


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)[:60]


def write_outputs(doc: dict[str, Any], out: Path) -> str:
    """Writes results.json, results.csv and leaderboard.md; returns the Markdown table."""
    table = leaderboard_markdown(
        _rows(doc),
        header=(
            f"# Leaderboard\n\npackage {doc.get('package_version')} · "
            f"commit {doc.get('git_commit', '')[:10]}\n"
        ),
    )
    atomic_write_json(out / "results.json", doc)
    atomic_write_text(out / "results.csv", episodes_csv(doc["runs"]))
    atomic_write_text(out / "leaderboard.md", table)
    return table


def _unique(items: list[Any], key: Callable[[Any], str]) -> list[Any]:
    seen: dict[str, Any] = {}
    for item in items:
        seen.setdefault(key(item), item)
    return list(seen.values())


def _merge(
    doc: dict[str, Any],
    traces: dict[str, dict[str, np.ndarray]],
    policies: list[Policy],
    suites: list[Suite],
    new_runs: dict[tuple[str, str], dict[str, Any]],
    new_traces: dict[str, dict[str, np.ndarray]],
) -> None:
    """Merges this run's policies, suites, rows and traces into ``doc`` and ``traces`` (from disk).

    This run's rows replace those of the same (policy, suite); rows whose suite digest is not the
    suite's recorded one and traces of rows that are gone or replaced are dropped.
    """
    for policy in policies:
        doc["policies"][policy.id] = {"label": policy.label, **policy.describe()}
    for suite in suites:
        doc["suites"][suite.name] = {
            "version": suite.version,
            "digest": suite.digest,
            "definition": suite.definition(),
        }
    runs = {(r["policy"], r["suite"]): r for r in doc["runs"]}
    for key, run in new_runs.items():
        runs[key] = run
        trace_key = f"{key[0]}|{key[1]}"
        traces.pop(trace_key, None)
        if trace_key in new_traces:
            traces[trace_key] = new_traces[trace_key]
    doc["runs"] = [
        r for r in runs.values() if doc["suites"].get(r["suite"], {}).get("digest") == r["suite_digest"]
    ]
    live = {f"{r['policy']}|{r['suite']}" for r in doc["runs"]}
    for key in [k for k in traces if k not in live]:
        del traces[key]
    current = {p.id for p in policies} | {r["policy"] for r in doc["runs"]}
    doc["policies"] = {pid: p for pid, p in doc["policies"].items() if pid in current}
    order = {(p.id, s.name): i for i, (p, s) in enumerate((p, s) for s in suites for p in policies)}
    doc["runs"].sort(
        key=lambda r: (order.get((r["policy"], r["suite"]), len(order)), r["suite"], r["policy"])
    )


def _evaluate_local(
    todo: list[tuple[Policy, Suite]], threads: int, figures: bool, progress: bool
) -> tuple[dict[tuple[str, str], dict[str, Any]], dict[str, dict[str, np.ndarray]]]:
    """The local evaluation: every (policy, suite) of ``todo`` in turn, in this process."""
    from tqdm.auto import tqdm

    total = sum(len(s.episodes) for _, s in todo)
    new_runs: dict[tuple[str, str], dict[str, Any]] = {}
    new_traces: dict[str, dict[str, np.ndarray]] = {}
    with tqdm(total=total, disable=not progress or not todo, unit="episode", desc="leaderboard") as bar:
        for policy, suite in todo:
            bar.set_postfix_str(f"{policy.label} on {suite.name}")
            episodes = evaluate_policy(policy, suite, threads=threads, on_group=bar.update)
            new_runs[(policy.id, suite.name)] = {
                "policy": policy.id,
                "suite": suite.name,
                "suite_digest": suite.digest,
                "episodes": episodes,
            }
            if figures:
                new_traces[f"{policy.id}|{suite.name}"] = record_trace(policy, suite, suite.episodes[0])
    return new_runs, new_traces


def run_leaderboard(
    policies: list[Policy],
    suites: list[Suite],
    out: Path,
    threads: int = 0,
    progress: bool = True,
    figures: bool = True,
    lock_timeout_s: float = LOCK_TIMEOUT_S,
    evaluate: Callable[..., Any] | None = None,
) -> tuple[dict[str, Any], list[LeaderboardRow], list[tuple[str, str]]]:
    """Evaluates every (policy, suite) pair not cached in ``out`` and rewrites the outputs.

    Policies with the same id and suites with the same name are taken once. The evaluation runs
    without the lock on ``out``; the merge with the results on disk and every write hold it, so
    concurrent runs into one ``out`` keep each other's rows. With ``figures=False`` no trace or
    figure is drawn, and when this run evaluated something, the figures it made out of date are
    removed: the summary figures, the torque figures of the suites and the tracking figures of
    the policies it evaluated (``spherical-gym plot`` redraws what the remaining traces allow).

    ``evaluate(todo, figures, progress)`` replaces the local evaluation of the (policy, suite)
    pairs not cached: it returns the new runs and traces as the local loop makes them
    (:class:`spherical_gym.distributed.RayEvaluator` runs them on a Ray cluster); caching, the
    merge and every output are the same.

    Returns the results document, the ranked rows and the (policy id, suite) pairs evaluated now.

    Raises:
        ValueError: ``out`` is a file, its results.json is not a results file, or the lock on
            ``out`` was not free within ``lock_timeout_s``.
    """
    policies = _unique(policies, key=lambda p: p.id)
    suites = _unique(suites, key=lambda s: s.name)
    with locked(out, lock_timeout_s):
        cached = {(r["policy"], r["suite"], r["suite_digest"]) for r in load_results(out)["runs"]}
    # A policy whose id does not cover everything it computes with (a module:callable that may
    # read weights from a file) is evaluated every time: a cached row could be a stale one.
    todo = [
        (p, s) for p in policies for s in suites if not p.cacheable or (p.id, s.name, s.digest) not in cached
    ]
    if evaluate is None:
        new_runs, new_traces = _evaluate_local(todo, threads, figures, progress)
    elif todo:
        new_runs, new_traces = evaluate(todo, figures, progress)
    else:
        new_runs, new_traces = {}, {}
    evaluated = list(new_runs)
    with locked(out, lock_timeout_s):
        # Re-read: another run may have written since this one looked at the cache.
        doc = load_results(out)
        traces = _load_traces(out)
        before = set(traces)
        _merge(doc, traces, policies, suites, new_runs, new_traces)
        doc["package_version"] = _package_version()
        doc["git_commit"] = _git_commit()
        doc["created_utc"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        if traces and (new_traces or before != set(traces)):
            _save_traces(out, traces)
        elif not traces:
            (out / "traces.npz").unlink(missing_ok=True)
        write_outputs(doc, out)
        if figures:
            draw_figures(doc, traces, out)
        else:
            keep = {path for path, _ in _figure_plan(doc, traces, out)}
            if new_runs:
                touched = {suite for _, suite in new_runs}
                keep -= {out / "figures" / "metrics.png", out / "figures" / "rmse_distribution.png"}
                keep -= {out / "figures" / f"torque_{suite}.png" for suite in touched}
                keep -= {
                    out / "figures" / f"tracking_{_slug(doc['policies'][pid]['label'])}.png"
                    for pid, _ in new_runs
                }
            _prune_figures(out, keep)
        # After the figures: the page shows only those on disk. (page imports this module.)
        from .page import write_page

        write_page(doc, out)
    return doc, _rows(doc), evaluated


def resolve_suites(name: str) -> list[Suite]:
    """``all`` → every leaderboard suite; otherwise a comma-separated list of suite names.

    Raises:
        ValueError: no suite named (empty or only commas), an unknown suite, or a superseded one
            (defined on an older physics version; the message names its replacement).
    """
    from .suites import SUITES

    if name.strip() == "all":
        return list(SUITES.values())
    names = [n.strip() for n in name.split(",") if n.strip()]
    if not names:
        raise ValueError(
            f"--suite {name!r} is empty: give a suite name, comma-separated names, or 'all' "
            "(spherical-gym suites --all lists them)"
        )
    return [check_runnable(get_suite(n)) for n in names]


def rows_as_dicts(rows: list[LeaderboardRow]) -> list[dict[str, Any]]:
    """Rows as plain dicts (for JSON output)."""
    return [asdict(r) for r in rows]
