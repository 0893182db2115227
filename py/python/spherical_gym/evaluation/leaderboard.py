"""The leaderboard job: evaluate policies on suites, cache results, write tables and figures.

Outputs under ``out`` (each written atomically):

- ``results.json`` — schema ``spherical-gym/results`` version 1: package version, git commit,
  suite definitions with digests, policy descriptions, per-episode metrics of every run;
- ``results.csv`` — one row per (policy, suite, episode);
- ``leaderboard.md`` — one row per policy and suite, ranked by the composite score;
- ``traces.npz`` and ``figures/*.png`` — tracking, torque, metric bars, error distributions.

A run (policy, suite) already in ``results.json`` with the same policy identity and suite digest
is reused, so adding a policy ranks it without re-running the others.
"""

from __future__ import annotations

import datetime as _dt
import io
import subprocess
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .io import atomic_write, atomic_write_json, atomic_write_text, read_json
from .plots import plot_error_distributions, plot_metric_bars, plot_torques, plot_tracking
from .policies import Policy
from .report import LeaderboardRow, aggregate, episodes_csv, leaderboard_markdown, rank_rows
from .runner import evaluate_policy, record_trace
from .suites import Suite, get_suite

__all__ = ["SCHEMA", "SCHEMA_VERSION", "draw_figures", "load_results", "run_leaderboard", "write_outputs"]

SCHEMA = "spherical-gym/results"
SCHEMA_VERSION = 1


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
    with np.load(path) as data:
        for key in data.files:
            run, _, field = key.rpartition("/")
            traces.setdefault(run, {})[field] = data[key]
    return traces


def _save_traces(out: Path, traces: dict[str, dict[str, np.ndarray]]) -> None:
    flat = {f"{run}/{field}": arr for run, fields in traces.items() for field, arr in fields.items()}
    buf = io.BytesIO()
    np.savez_compressed(buf, **flat)
    atomic_write(out / "traces.npz", lambda fh: fh.write(buf.getvalue()), mode="wb")


def draw_figures(doc: dict[str, Any], traces: dict[str, dict[str, np.ndarray]], out: Path) -> list[Path]:
    """Draws every figure of a results document into ``out/figures``; returns the paths."""
    figures = out / "figures"
    labels = {pid: p["label"] for pid, p in doc["policies"].items()}
    written: list[Path] = []
    rows = _rows(doc)
    if rows:
        plot_metric_bars(rows, figures / "metrics.png")
        written.append(figures / "metrics.png")
        per_run = {(r["suite"], labels[r["policy"]]): r["episodes"] for r in doc["runs"]}
        plot_error_distributions(per_run, figures / "rmse_distribution.png")
        written.append(figures / "rmse_distribution.png")
    suites = list(dict.fromkeys(r["suite"] for r in doc["runs"]))
    # Tracking: one episode per policy, on the disturbed suite when it was run (the paper's case).
    tracking_suite = {}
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
        plot_tracking(traces[f"{policy}|{suite}"], title, path)
        written.append(path)
    for suite in suites:
        suite_traces = {
            labels[run["policy"]]: traces[f"{run['policy']}|{suite}"]
            for run in doc["runs"]
            if run["suite"] == suite and f"{run['policy']}|{suite}" in traces
        }
        if suite_traces:
            path = figures / f"torque_{suite}.png"
            plot_torques(suite_traces, f"Applied torque on {suite} (first episode)", path)
            written.append(path)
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


def run_leaderboard(
    policies: list[Policy],
    suites: list[Suite],
    out: Path,
    threads: int = 0,
    progress: bool = True,
    figures: bool = True,
) -> tuple[dict[str, Any], list[LeaderboardRow], list[tuple[str, str]]]:
    """Evaluates every (policy, suite) pair not cached in ``out`` and rewrites the outputs.

    Returns the results document, the ranked rows and the (policy id, suite) pairs evaluated now.
    """
    from tqdm.auto import tqdm

    out.mkdir(parents=True, exist_ok=True)
    doc = load_results(out)
    traces = _load_traces(out)
    cached = {(r["policy"], r["suite"], r["suite_digest"]) for r in doc["runs"]}
    todo = [(p, s) for p in policies for s in suites if (p.id, s.name, s.digest) not in cached]
    total = sum(len(s.episodes) for _, s in todo)
    evaluated = []
    with tqdm(total=total, disable=not progress or not todo, unit="episode", desc="leaderboard") as bar:
        for policy, suite in todo:
            bar.set_postfix_str(f"{policy.label} on {suite.name}")
            episodes = evaluate_policy(policy, suite, threads=threads, on_group=bar.update)
            doc["runs"] = [
                r for r in doc["runs"] if not (r["policy"] == policy.id and r["suite"] == suite.name)
            ]
            doc["runs"].append(
                {"policy": policy.id, "suite": suite.name, "suite_digest": suite.digest, "episodes": episodes}
            )
            doc["policies"][policy.id] = {"label": policy.label, **policy.describe()}
            doc["suites"][suite.name] = {
                "version": suite.version,
                "digest": suite.digest,
                "definition": suite.definition(),
            }
            if figures:
                traces[f"{policy.id}|{suite.name}"] = record_trace(policy, suite, suite.episodes[0])
            evaluated.append((policy.id, suite.name))
    for policy in policies:
        doc["policies"].setdefault(policy.id, {"label": policy.label, **policy.describe()})
    order = {(p.id, s.name): i for i, (p, s) in enumerate((p, s) for s in suites for p in policies)}
    doc["runs"].sort(
        key=lambda r: (order.get((r["policy"], r["suite"]), len(order)), r["suite"], r["policy"])
    )
    doc["package_version"] = _package_version()
    doc["git_commit"] = _git_commit()
    doc["created_utc"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    if figures and evaluated:
        _save_traces(out, traces)
    write_outputs(doc, out)
    if figures:
        draw_figures(doc, traces, out)
    return doc, _rows(doc), evaluated


def resolve_suites(name: str) -> list[Suite]:
    """``all`` → every leaderboard suite; otherwise a comma-separated list of suite names."""
    from .suites import SUITES

    if name == "all":
        return list(SUITES.values())
    return [get_suite(n.strip()) for n in name.split(",") if n.strip()]


def rows_as_dicts(rows: list[LeaderboardRow]) -> list[dict[str, Any]]:
    """Rows as plain dicts (for JSON output)."""
    return [asdict(r) for r in rows]
