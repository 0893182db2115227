"""The leaderboard page: a static ``index.html`` and one page per policy, drawn from results.json.

Files under ``out`` (each written atomically; call :func:`write_page` holding the lock on ``out``):

- ``index.html`` — the ranked table of every suite, sortable by every column (click a header), the
  summary figures and each suite's torque figure, the list of policies, and links to
  ``results.json``, ``results.csv`` and ``leaderboard.md``;
- ``policies/<label>-<hash>.html`` — one page per policy: its description and identity (gains, or
  the hash of its files), its rank and per-episode results on every suite, its trace figures.

The pages are static and everything they need is in ``out``: links are relative, the style sheet
and the sorting script (``static/page.css`` and ``static/sortable.js`` of this package) are
inlined, and nothing is fetched at view time, so the folder works from ``file://`` and from any
static host. A Content-Security-Policy allows only that one inline script, the inline style and
images of the same origin. Everything that comes from results (labels, descriptions, paths, suite,
scenario and termination names) is HTML-escaped with :func:`html.escape`. Only figures that exist
on disk are shown, so ``--no-figures`` and pruned figures leave no broken image. Pages of policies
that are no longer in the results are removed (only ``*.html`` in ``policies/``).
"""

from __future__ import annotations

import base64
import functools
import hashlib
import html
import json
import math
from collections.abc import Iterable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import quote

from .io import atomic_write_text
from .report import LeaderboardRow, _fmt, aggregate, rank_rows

__all__ = ["INDEX_NAME", "POLICY_DIR", "policy_page_name", "render_index", "render_policy", "write_page"]

#: The leaderboard page in the output directory.
INDEX_NAME = "index.html"
#: The folder of the per-policy pages (every ``*.html`` in it is this module's).
POLICY_DIR = "policies"
#: Files the index links to when they exist, with the text of the link.
_DATA_FILES = (
    ("results.json", "results.json (everything)"),
    ("results.csv", "results.csv (one row per episode)"),
    ("leaderboard.md", "leaderboard.md"),
)
#: Columns of a per-episode table: (results key, header, kind).
_EPISODE_COLUMNS = (
    ("scenario", "scenario", "text"),
    ("trajectory", "trajectory", "text"),
    ("seed", "seed", "int"),
    ("rmse_deg", "rmse [°]", "num"),
    ("max_err_deg", "max err [°]", "num"),
    ("iae", "iae [rad·s]", "num"),
    ("chattering", "chattering [1/s]", "num"),
    ("hf_power", "hf power", "num"),
    ("energy_j", "energy [J]", "num"),
    ("saturation", "saturation", "pct"),
    ("failed", "failed", "bool"),
    ("steps", "steps", "int"),
    ("termination", "termination", "text"),
)
_SCORE_NOTE = "score = rmse/0.1° + chattering/100 s⁻¹ + energy/1 J + 100·failure rate (lower is better)."


def _e(text: Any) -> str:
    """``text`` as HTML text or attribute value (``&``, ``<``, ``>``, ``"`` and ``'`` escaped)."""
    return html.escape(str(text), quote=True)


def _href(relative: str) -> str:
    """A relative link (POSIX path) as an escaped, percent-encoded attribute value."""
    return _e(quote(relative))


@functools.cache
def _asset(name: str) -> str:
    """A file of ``static/`` in this package (package data, shipped in the wheel)."""
    return (resources.files("spherical_gym.evaluation") / "static" / name).read_text(encoding="utf-8")


def _slug(label: str) -> str:
    # The figure names are the leaderboard's; it imports this module, so import it when needed.
    from .leaderboard import _slug as leaderboard_slug

    return leaderboard_slug(label)


def policy_page_name(policy_id: str, label: str) -> str:
    """The page of a policy, relative to the output directory: ``policies/<label>-<hash>.html``.

    The hash (of the policy id) keeps pages apart when two policies' labels are the same, as two
    model files of one name in different folders are.
    """
    digest = hashlib.sha256(policy_id.encode("utf-8")).hexdigest()[:10]
    return f"{POLICY_DIR}/{_slug(label)[:40]}-{digest}.html"


def _data_value(x: Any) -> str:
    """A number as a sort key for sortable.js ('' for a missing value, which sorts last)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return ""
    if math.isnan(v):
        return ""
    if math.isinf(v):
        return "Infinity" if v > 0 else "-Infinity"
    return repr(v)


def _num_cell(value: Any, text: str) -> str:
    return f'<td class="num" data-value="{_e(_data_value(value))}">{_e(text)}</td>'


def _text_cell(text: Any) -> str:
    return f"<td>{_e(text)}</td>"


def _table(headers: Sequence[str], rows: Iterable[str], caption: str = "") -> str:
    """A sortable table; ``rows`` are rendered ``<tr>`` elements, headers are escaped here."""
    head = "".join(f'<th scope="col"><button type="button">{_e(h)}</button></th>' for h in headers)
    cap = f"<caption>{_e(caption)}</caption>" if caption else ""
    body = "\n".join(rows)
    return (
        f'<table class="sortable">{cap}\n<thead><tr>{head}</tr></thead>\n'
        f"<tbody>\n{body}\n</tbody>\n</table>\n"
    )


def _figure(out: Path, relative_to_out: str, prefix: str, caption: str) -> str:
    """An image of ``out/relative_to_out`` with a caption, or '' when the file does not exist.

    Only files directly in ``out/figures`` are shown (a suite name from results cannot point
    elsewhere).
    """
    path = out / relative_to_out
    if path.parent.resolve() != (out / "figures").resolve() or not path.is_file():
        return ""
    src = _href(prefix + relative_to_out)
    return (
        f'<figure><a href="{src}"><img src="{src}" alt="{_e(caption)}"></a>'
        f"<figcaption>{_e(caption)}</figcaption></figure>\n"
    )


def _document(title: str, body: str) -> str:
    script = _asset("sortable.js")
    script_hash = base64.b64encode(hashlib.sha256(script.encode("utf-8")).digest()).decode("ascii")
    csp = (
        "default-src 'none'; img-src 'self' data:; style-src 'unsafe-inline'; "
        f"script-src 'sha256-{script_hash}'; base-uri 'none'; form-action 'none'"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f'<meta http-equiv="Content-Security-Policy" content="{_e(csp)}">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        # No favicon request (a static host without one would log a 404).
        '<link rel="icon" href="data:,">\n'
        f"<title>{_e(title)}</title>\n<style>\n{_asset('page.css')}</style>\n</head>\n<body>\n"
        f"{body}<script>{script}</script>\n</body>\n</html>\n"
    )


def _ranked(doc: dict[str, Any]) -> list[tuple[LeaderboardRow, str]]:
    """Every run's leaderboard row with its policy id, ranked within each suite."""
    labels = {pid: p.get("label", pid) for pid, p in doc["policies"].items()}
    pairs = [
        (aggregate(labels.get(r["policy"], r["policy"]), r["suite"], r["episodes"]), r) for r in doc["runs"]
    ]
    policy_of = {id(row): run["policy"] for row, run in pairs}
    return [(row, policy_of[id(row)]) for row in rank_rows([row for row, _ in pairs])]


def _suite_meta(doc: dict[str, Any], suite: str) -> str:
    info = doc["suites"].get(suite, {})
    definition = info.get("definition", {})
    parts = [f"physics {info.get('version', '?')}", f"digest {info.get('digest', '?')}"]
    if "episodes" in definition:
        parts.append(f"{len(definition['episodes'])} episodes")
    if "horizon_steps" in definition and "dt_s" in definition:
        parts.append(f"{definition['horizon_steps']} steps of {definition['dt_s'] * 1000:g} ms")
    return " · ".join(parts)


def _suite_anchor(suite: str) -> str:
    return "suite-" + _slug(suite)


def _row_cells(row: LeaderboardRow) -> list[str]:
    """Cells of one leaderboard row from rmse to score (as in leaderboard.md)."""
    return [
        _num_cell(row.rmse_deg, f"{_fmt(row.rmse_deg)} ± {_fmt(row.rmse_ci95, 2)}"),
        _num_cell(row.max_err_deg, _fmt(row.max_err_deg)),
        _num_cell(row.chattering, _fmt(row.chattering)),
        _num_cell(row.hf_power, _fmt(row.hf_power, 2)),
        _num_cell(row.energy_j, _fmt(row.energy_j)),
        _num_cell(row.saturation, f"{row.saturation:.1%}"),
        _num_cell(row.failure_rate, f"{row.failure_rate:.0%}"),
        _num_cell(row.score, _fmt(row.score)),
    ]


_METRIC_HEADERS = (
    "rmse [°] (95% CI)",
    "max err [°]",
    "chattering [1/s]",
    "hf power",
    "energy [J]",
    "saturation",
    "failure",
    "score",
)


def render_index(doc: dict[str, Any], out: Path) -> str:
    """The HTML of ``index.html`` for a results document whose files are in ``out``."""
    ranked = _ranked(doc)
    parts = ["<h1>spherical-gym leaderboard</h1>\n"]
    meta = [
        f"package {doc.get('package_version', 'unknown')}",
        f"commit {str(doc.get('git_commit', 'unknown'))[:10]}",
        f"written {doc.get('created_utc', 'unknown')} UTC",
    ]
    parts.append(f'<p class="meta">{_e(" · ".join(meta))}</p>\n')
    links = [
        f'<a href="{_href(name)}">{_e(text)}</a>' for name, text in _DATA_FILES if (out / name).is_file()
    ]
    if links:
        parts.append(f"<p>Data: {' · '.join(links)}</p>\n")
    parts.append(
        f"<p>{_e(_SCORE_NOTE)} Ranked by score within each suite; click a column header to sort.</p>\n"
    )
    if not ranked:
        parts.append("<p>No results yet.</p>\n")
    labels = {pid: p.get("label", pid) for pid, p in doc["policies"].items()}
    suites = list(dict.fromkeys(row.suite for row, _ in ranked))
    figures = [
        _figure(out, "figures/metrics.png", "", "Metrics per policy and suite (lower is better)"),
        _figure(out, "figures/rmse_distribution.png", "", "Per-episode rmse of every policy"),
        *(
            _figure(out, f"figures/torque_{suite}.png", "", f"Applied torque on {suite} (first episode)")
            for suite in suites
        ),
    ]
    contents = [(_suite_anchor(suite), suite) for suite in suites]
    contents += [("policies", "policies")] if doc["policies"] else []
    contents += [("figures", "figures")] if any(figures) else []
    if contents:
        items = " · ".join(f'<a href="#{_e(quote(anchor))}">{_e(text)}</a>' for anchor, text in contents)
        parts.append(f"<nav><p>Contents: {items}</p></nav>\n")
    for suite in suites:
        parts.append(f'<section id="{_e(_suite_anchor(suite))}">\n<h2>{_e(suite)}</h2>\n')
        parts.append(f'<p class="meta">{_e(_suite_meta(doc, suite))}</p>\n')
        rows = []
        for row, pid in ranked:
            if row.suite != suite:
                continue
            page = policy_page_name(pid, labels.get(pid, pid))
            link = f'<td><a href="{_href(page)}">{_e(row.policy)}</a></td>'
            cells = [_num_cell(row.rank, str(row.rank)), link, _num_cell(row.episodes, str(row.episodes))]
            rows.append(f'<tr data-policy="{_e(pid)}">{"".join(cells + _row_cells(row))}</tr>')
        parts.append(
            _table(("rank", "policy", "episodes", *_METRIC_HEADERS), rows, f"Leaderboard on {suite}")
        )
        parts.append("</section>\n")
    if doc["policies"]:
        parts.append('<section id="policies">\n<h2>Policies</h2>\n')
        rows = [
            f'<tr data-policy="{_e(pid)}"><td><a href="{_href(policy_page_name(pid, labels[pid]))}">'
            f"{_e(labels[pid])}</a></td>{_text_cell(p.get('kind', ''))}{_text_cell(pid)}</tr>"
            # By label, then id: the same results.json (keys sorted on disk) gives the same page.
            for pid, p in sorted(doc["policies"].items(), key=lambda item: (labels[item[0]], item[0]))
        ]
        parts.append(_table(("policy", "kind", "identity (policy id)"), rows, "Every policy in results.json"))
        parts.append("</section>\n")
    if any(figures):
        parts.append('<section id="figures">\n<h2>Figures</h2>\n' + "".join(figures) + "</section>\n")
    return _document("spherical-gym leaderboard", "".join(parts))


def _json_text(value: Any) -> str:
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, ensure_ascii=False)


def _identity(pid: str, description: dict[str, Any]) -> list[tuple[str, str]]:
    """What makes this policy this policy: its gains, or the hash of its files or source."""
    items = []
    if "gains" in description:
        gains = description["gains"]
        items.append(("gains", _json_text(gains) if gains else "defaults (no gains given)"))
    hashes = [part for part in pid.split(":")[1:] if _is_hash(part)]
    if hashes:
        items.append(("content hash (SHA-256, first 16 hex digits per file)", hashes[-1]))
    items.append(("policy id", pid))
    return items


def _is_hash(text: str) -> bool:
    pieces = text.split("+")
    return all(len(p) >= 12 and all(c in "0123456789abcdef" for c in p) for p in pieces)


def render_policy(doc: dict[str, Any], policy_id: str, out: Path) -> str:
    """The HTML of one policy's page (it lies in ``out/policies``, so links start with ``../``)."""
    description = doc["policies"][policy_id]
    label = description.get("label", policy_id)
    parts = [
        '<p><a href="../index.html">← leaderboard</a></p>\n',
        f'<h1>{_e(label)}</h1>\n<h2>Description</h2>\n<dl class="description">\n',
    ]
    fields = _identity(policy_id, description)
    fields += [
        (key, _json_text(description[key])) for key in sorted(description) if key not in ("label", "gains")
    ]
    parts += [f"<dt>{_e(key)}</dt><dd>{_e(value)}</dd>\n" for key, value in fields]
    parts.append("</dl>\n<h2>Results</h2>\n")
    ranked = _ranked(doc)
    runs = [r for r in doc["runs"] if r["policy"] == policy_id]
    if not runs:
        parts.append("<p>No results on any suite.</p>\n")
    for run in runs:
        suite = run["suite"]
        in_suite = [row for row, _ in ranked if row.suite == suite]
        mine = next(row for row, pid in ranked if pid == policy_id and row.suite == suite)
        parts.append(
            f'<section id="{_e(_suite_anchor(suite))}">\n<h3><a href="../index.html#'
            f'{_e(quote(_suite_anchor(suite)))}">{_e(suite)}</a></h3>\n'
            f'<p class="meta">{_e(_suite_meta(doc, suite))}</p>\n'
        )
        summary = _num_cell(mine.rank, f"{mine.rank} of {len(in_suite)}") + "".join(_row_cells(mine))
        parts.append(_table(("rank", *_METRIC_HEADERS), [f"<tr>{summary}</tr>"], f"{label} on {suite}"))
        rows = []
        for i, ep in enumerate(run["episodes"]):
            cells = [_num_cell(i, str(i))]
            for key, _, kind in _EPISODE_COLUMNS:
                value = ep.get(key)
                if kind == "text":
                    cells.append(_text_cell("" if value is None else value))
                elif value is None:
                    cells.append(_num_cell(None, "–"))
                elif kind == "int":
                    cells.append(_num_cell(value, str(value)))
                elif kind == "bool":
                    cells.append(_num_cell(int(bool(value)), "yes" if value else "no"))
                elif kind == "pct":
                    cells.append(_num_cell(value, f"{float(value):.1%}"))
                else:
                    cells.append(_num_cell(value, _fmt(float(value))))
            rows.append(f"<tr>{''.join(cells)}</tr>")
        headers = ("episode", *(header for _, header, _ in _EPISODE_COLUMNS))
        parts.append(_table(headers, rows, f"Every episode of {label} on {suite}"))
        parts.append("</section>\n")
    figures = []
    slugs = [_slug(p.get("label", pid)) for pid, p in doc["policies"].items()]
    # Two labels with one slug share the tracking figure's name: it may be the other policy's.
    if slugs.count(_slug(label)) == 1:
        figures.append(_figure(out, f"figures/tracking_{_slug(label)}.png", "../", f"Tracking of {label}"))
    for run in runs:
        suite = run["suite"]
        figures.append(
            _figure(out, f"figures/torque_{suite}.png", "../", f"Applied torque on {suite}, every policy")
        )
    if any(figures):
        parts.append("<h2>Traces</h2>\n" + "".join(figures))
    return _document(f"{label} · spherical-gym leaderboard", "".join(parts))


def write_page(doc: dict[str, Any], out: Path) -> list[Path]:
    """Writes ``index.html`` and every policy page of ``doc`` into ``out``; returns the paths.

    Policy pages are written before the index, so the index never links to a missing page, and
    pages of policies no longer in ``doc`` are removed after it. Write the figures first: only
    those on disk are shown. Call it holding :func:`~.leaderboard.locked` when other runs may
    write ``out``.
    """
    written = []
    for pid in doc["policies"]:
        path = out / policy_page_name(pid, doc["policies"][pid].get("label", pid))
        atomic_write_text(path, render_policy(doc, pid, out))
        written.append(path)
    atomic_write_text(out / INDEX_NAME, render_index(doc, out))
    keep = set(written)
    for path in (out / POLICY_DIR).glob("*.html"):
        if path not in keep and path.is_file():
            path.unlink(missing_ok=True)
    return [*written, out / INDEX_NAME]
