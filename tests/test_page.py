"""The leaderboard page (issue 15): HTML generation, and the page in a real headless Chromium.

The results come from a real leaderboard run (smoke-v4, 2 episodes; smc and pid). The browser
tests use the distribution's chromium and chromedriver (`apt-get install chromium
chromium-driver`, which .ci/run does) through selenium, with no driver download, and skip with the
reason where either is missing.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import threading
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from spherical_gym.cli import main
from spherical_gym.evaluation.io import atomic_write_json
from spherical_gym.evaluation.leaderboard import load_results, resolve_suites, run_leaderboard
from spherical_gym.evaluation.page import INDEX_NAME, POLICY_DIR, policy_page_name, write_page
from spherical_gym.evaluation.policies import resolve_policy
from spherical_gym.evaluation.report import aggregate

# Markup in a label and in a description field: it must show as text and never run.
EVIL_LABEL = "<script>window.__injected = 1</script>&\"'"
EVIL_PATH = '/models/<img src=x onerror="window.__injected = 2">.zip'


class _Page(HTMLParser):
    """The parts of a page the tests check: links, ids, scripts, texts of some elements."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.links: list[tuple[str, str]] = []  # (tag, url)
        self.ids: set[str] = set()
        self.scripts: list[dict[str, str | None]] = []
        self.texts: dict[str, list[str]] = {"a": [], "h1": [], "dd": [], "title": []}
        self._open: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"])
        for name in ("href", "src"):
            if a.get(name) is not None:
                self.links.append((tag, a[name]))
        if tag == "script":
            self.scripts.append(a)
        if tag in self.texts:
            self._open.append(tag)
            self.texts[tag].append("")

    def handle_endtag(self, tag: str) -> None:
        if self._open and self._open[-1] == tag:
            self._open.pop()

    def handle_data(self, data: str) -> None:
        for tag in self._open:
            self.texts[tag][-1] += data


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    return page


def _pages(out: Path) -> list[Path]:
    return [out / INDEX_NAME, *sorted((out / POLICY_DIR).glob("*.html"))]


@pytest.fixture(scope="module")
def board(tmp_path_factory) -> Path:
    """A leaderboard of smc and pid on smoke-v4, with figures."""
    out = tmp_path_factory.mktemp("board")
    run_leaderboard(
        [resolve_policy("smc"), resolve_policy("pid")], resolve_suites("smoke-v4"), out, progress=False
    )
    return out


def _copy(board: Path, tmp_path: Path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(board, out)
    return out


@pytest.fixture(scope="module")
def evil_board(board: Path, tmp_path_factory) -> Path:
    """The board with smc relabelled as markup and a description path holding markup."""
    out = tmp_path_factory.mktemp("evil") / "board"
    shutil.copytree(board, out)
    doc = load_results(out)
    doc["policies"]["builtin:smc"]["label"] = EVIL_LABEL
    doc["policies"]["builtin:smc"]["path"] = EVIL_PATH
    atomic_write_json(out / "results.json", doc)
    write_page(doc, out)
    return out


# rmse of the policies added to the board by `wide_board`: sorted by value they are in another
# order than sorted by their text ("0.25 ± 0" < "12 ± 0" < "2.5e-05 ± 0").
WIDE_RMSE = {"a": 0.5, "b": 0.25, "c": 12.0, "d": 2.5e-5, "e": 3.0, "f": 100.0}


@pytest.fixture(scope="module")
def wide_board(board: Path, tmp_path_factory) -> Path:
    """The board with six more (made-up) rows; one has a single episode (no CI) and no chattering."""
    out = tmp_path_factory.mktemp("wide") / "board"
    shutil.copytree(board, out)
    doc = load_results(out)
    base = next(r for r in doc["runs"] if r["policy"] == "builtin:smc")
    for name, rmse in WIDE_RMSE.items():
        pid = f"test:{name}"
        doc["policies"][pid] = {"label": f"policy-{name}", "kind": "test"}
        episodes = [dict(ep, rmse_deg=rmse, chattering=7 * rmse) for ep in base["episodes"]]
        if name == "f":
            episodes = [dict(episodes[0], chattering=float("nan"))]
        doc["runs"].append({**base, "policy": pid, "episodes": episodes})
    atomic_write_json(out / "results.json", doc)
    write_page(doc, out)
    return out


# --- HTML generation, no browser ---------------------------------------------------------------


def test_leaderboard_writes_a_page_for_every_policy(board: Path):
    doc = load_results(board)
    assert (board / INDEX_NAME).is_file()
    index = _parse(board / INDEX_NAME)
    assert sorted(doc["policies"]) == ["builtin:pid", "builtin:smc"]
    for pid, policy in doc["policies"].items():
        page = policy_page_name(pid, policy["label"])
        assert (board / page).is_file(), page
        assert ("a", page) in index.links
        assert policy["label"] in index.texts["a"]
        own = _parse(board / page)
        assert own.texts["h1"] == [policy["label"]]
        assert own.texts["title"] == [f"{policy['label']} · spherical-gym leaderboard"]
        assert pid in own.texts["dd"]
    assert sorted(p.name for p in (board / POLICY_DIR).iterdir()) == sorted(
        Path(policy_page_name(pid, p["label"])).name for pid, p in doc["policies"].items()
    )
    for name in ("results.json", "results.csv", "figures/metrics.png", "figures/torque_smoke-v4.png"):
        assert ("a", name) in index.links, name


def test_every_link_resolves_to_a_file_that_exists(board: Path):
    checked = 0
    for path in _pages(board):
        page = _parse(path)
        assert len(page.scripts) == 1 and page.scripts[0].get("src") is None, path
        for tag, url in page.links:
            parts = urlsplit(url)
            assert not parts.scheme or parts.scheme == "data", f"{path.name}: {tag} {url} leaves the folder"
            if parts.scheme == "data":
                continue
            target = (path.parent / unquote(parts.path)).resolve() if parts.path else path
            assert target.is_file(), f"{path.name}: {tag} {url} -> {target}"
            assert board.resolve() in target.parents, f"{path.name}: {url} leaves {board}"
            if parts.fragment:
                assert parts.fragment in _parse(target).ids, f"{path.name}: {url} has no such anchor"
            checked += 1
    assert checked > 10


def test_policy_page_has_identity_episodes_and_traces(board: Path):
    doc = load_results(board)
    page = _parse(board / policy_page_name("builtin:smc", "smc"))
    text = (board / policy_page_name("builtin:smc", "smc")).read_text(encoding="utf-8")
    assert "defaults (no gains given)" in page.texts["dd"]
    run = next(r for r in doc["runs"] if r["policy"] == "builtin:smc")
    for ep in run["episodes"]:
        assert f"<td>{ep['scenario']}</td><td>{ep['trajectory']}</td>" in text
        assert f'data-value="{float(ep["rmse_deg"])!r}"' in text
    assert ("img", "../figures/tracking_smc.png") in page.links
    assert ("img", "../figures/torque_smoke-v4.png") in page.links


def test_rmse_cells_sort_by_their_mean(board: Path):
    doc = load_results(board)
    text = (board / INDEX_NAME).read_text(encoding="utf-8")
    for run in doc["runs"]:
        row = aggregate(run["policy"], run["suite"], run["episodes"])
        assert f'data-value="{row.rmse_deg!r}">' in text
        assert " ± " in text


def test_markup_from_results_is_escaped(evil_board: Path):
    for path in _pages(evil_board):
        text = path.read_text(encoding="utf-8")
        assert "<script>window.__injected" not in text, path
        assert "<img src=x" not in text, path
        assert len(_parse(path).scripts) == 1, path
    index = _parse(evil_board / INDEX_NAME)
    assert EVIL_LABEL in index.texts["a"]
    assert "&lt;script&gt;window.__injected = 1&lt;/script&gt;&amp;&quot;&#x27;" in (
        evil_board / INDEX_NAME
    ).read_text(encoding="utf-8")
    page = _parse(evil_board / policy_page_name("builtin:smc", EVIL_LABEL))
    assert page.texts["h1"] == [EVIL_LABEL]
    assert EVIL_PATH in page.texts["dd"]


def test_stale_policy_pages_are_removed(board: Path, tmp_path: Path):
    out = _copy(board, tmp_path)
    foreign = out / POLICY_DIR / "notes.txt"
    foreign.write_text("not a page")
    doc = load_results(out)
    gone = out / policy_page_name("builtin:pid", "pid")
    assert gone.is_file()
    del doc["policies"]["builtin:pid"]
    doc["runs"] = [r for r in doc["runs"] if r["policy"] != "builtin:pid"]
    write_page(doc, out)
    assert not gone.exists()
    assert (out / policy_page_name("builtin:smc", "smc")).is_file()
    assert foreign.read_text() == "not a page"
    assert policy_page_name("builtin:pid", "pid") not in (out / INDEX_NAME).read_text(encoding="utf-8")


def test_missing_figures_leave_no_broken_image(board: Path, tmp_path: Path):
    out = _copy(board, tmp_path)
    shutil.rmtree(out / "figures")
    write_page(load_results(out), out)
    for path in _pages(out):
        assert not [url for tag, url in _parse(path).links if tag == "img" or "figures/" in url], path


def test_no_figures_run_writes_the_page(tmp_path: Path):
    out = tmp_path / "plain"
    run_leaderboard([resolve_policy("pid")], resolve_suites("smoke-v4"), out, progress=False, figures=False)
    assert ("a", policy_page_name("builtin:pid", "pid")) in _parse(out / INDEX_NAME).links
    assert not (out / "figures").exists()


def test_plot_redraws_the_page(board: Path, tmp_path: Path, capsys):
    out = _copy(board, tmp_path)
    (out / INDEX_NAME).unlink()
    shutil.rmtree(out / POLICY_DIR)
    assert main(["plot", "--out", str(out)]) == 0
    assert str(out / INDEX_NAME) in capsys.readouterr().out
    assert (out / INDEX_NAME).read_text(encoding="utf-8") == (board / INDEX_NAME).read_text(encoding="utf-8")
    assert (out / policy_page_name("builtin:smc", "smc")).is_file()


# --- In a real browser -------------------------------------------------------------------------


def _chromium() -> tuple[str, str]:
    """Paths of the system Chromium and chromedriver, or a skip saying which is missing."""
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = (
        "/usr/bin/chromedriver"
        if os.access("/usr/bin/chromedriver", os.X_OK)
        else shutil.which("chromedriver")
    )
    if not browser or not driver:
        missing = " and ".join(n for n, p in (("chromium", browser), ("chromedriver", driver)) if not p)
        pytest.skip(f"{missing} not installed (apt-get install chromium chromium-driver; .ci/run does)")
    return browser, driver


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    browser_path, driver_path = _chromium()
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium is not installed (pip install .[test])"
    )
    from selenium.webdriver.chrome.service import Service

    # Never let selenium-manager fetch a driver or a browser: the system ones are given.
    os.environ["SE_OFFLINE"] = "true"
    options = webdriver.ChromeOptions()
    options.binary_location = browser_path
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def served(board: Path) -> Iterator[str]:
    """The board on a local static HTTP server (as on any static host); yields its base URL."""

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=board))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def _open(driver, url: str) -> None:
    """Loads ``url`` and fails on any console error or image that did not load."""
    driver.get_log("browser")  # drop what earlier pages logged
    driver.get(url)
    _check_clean(driver)


def _check_clean(driver) -> None:
    """Fails on any console error logged since the last read, or an image that did not load."""
    from selenium.webdriver.support.ui import WebDriverWait

    # A click that navigates may return before the new page (and its images) finished loading.
    WebDriverWait(driver, 10).until(lambda d: d.execute_script("return document.readyState") == "complete")
    url = driver.current_url
    errors = [entry for entry in driver.get_log("browser") if entry["level"] in ("SEVERE", "ERROR")]
    assert not errors, f"console errors on {url}: {errors}"
    broken = driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src);"
    )
    assert not broken, f"images that did not load on {url}: {broken}"


def _order(driver) -> list[str]:
    rows = driver.find_elements("css selector", "#suite-smoke-v4 tbody tr")
    return [row.get_attribute("data-policy") for row in rows]


@pytest.mark.parametrize("via", ["file", "http"])
def test_page_loads_without_console_errors_and_lists_every_policy(
    browser, board: Path, served: str, via: str
):
    url = (board / INDEX_NAME).as_uri() if via == "file" else served + INDEX_NAME
    _open(browser, url)
    assert browser.title == "spherical-gym leaderboard"
    doc = json.loads((board / "results.json").read_text())
    assert sorted(_order(browser)) == sorted(doc["policies"])
    links = [a.text for a in browser.find_elements("css selector", "#policies tbody a")]
    assert sorted(links) == sorted(p["label"] for p in doc["policies"].values())
    assert len(browser.find_elements("css selector", "img")) == 3


def test_sorting_a_column_reorders_the_rows(browser, board: Path):
    _open(browser, (board / INDEX_NAME).as_uri())
    doc = load_results(board)
    rmse = {r["policy"]: aggregate(r["policy"], r["suite"], r["episodes"]).rmse_deg for r in doc["runs"]}
    by_rmse = sorted(rmse, key=rmse.get)
    ranked = _order(browser)
    assert ranked != by_rmse, (
        "pick a column whose order differs from the rank for this test to mean something"
    )

    def click(header: str) -> None:
        button = browser.find_element(
            "xpath", f"//section[@id='suite-smoke-v4']//th/button[normalize-space()='{header}']"
        )
        button.click()

    click("rmse [°] (95% CI)")
    assert _order(browser) == by_rmse
    click("rmse [°] (95% CI)")
    assert _order(browser) == by_rmse[::-1]
    th = browser.find_element("xpath", "//section[@id='suite-smoke-v4']//th[@aria-sort]")
    assert th.get_attribute("aria-sort") == "descending"
    click("policy")
    assert _order(browser) == sorted(rmse, key=lambda pid: doc["policies"][pid]["label"])
    click("rank")
    assert _order(browser) == ranked


def test_policy_link_opens_its_page(browser, board: Path):
    _open(browser, (board / INDEX_NAME).as_uri())
    browser.find_element("css selector", "#suite-smoke-v4 tr[data-policy='builtin:smc'] a").click()
    assert browser.current_url == (board / policy_page_name("builtin:smc", "smc")).as_uri()
    _check_clean(browser)
    assert browser.title == "smc · spherical-gym leaderboard"
    assert browser.find_element("css selector", "h1").text == "smc"
    run = next(r for r in load_results(board)["runs"] if r["policy"] == "builtin:smc")
    rows = browser.find_elements("css selector", "#suite-smoke-v4 table:nth-of-type(2) tbody tr")
    seeds = [row.find_elements("css selector", "td")[3].text for row in rows]
    assert seeds == [str(ep["seed"]) for ep in run["episodes"]]
    assert len(browser.find_elements("css selector", "img")) == 2
    browser.find_element("link text", "← leaderboard").click()
    assert browser.title == "spherical-gym leaderboard"


def test_markup_in_results_renders_as_text(browser, evil_board: Path):
    _open(browser, (evil_board / INDEX_NAME).as_uri())
    link = browser.find_element("css selector", "#suite-smoke-v4 tr[data-policy='builtin:smc'] a")
    assert link.text == EVIL_LABEL
    assert browser.execute_script("return window.__injected === undefined;")
    link.click()
    _check_clean(browser)
    assert browser.find_element("css selector", "h1").text == EVIL_LABEL
    assert EVIL_PATH in [dd.text for dd in browser.find_elements("css selector", "dd")]
    assert browser.execute_script("return window.__injected === undefined;")


def test_every_column_sorts_numbers_by_value_and_missing_last(browser, wide_board: Path):
    _open(browser, (wide_board / INDEX_NAME).as_uri())
    doc = load_results(wide_board)
    rmse = {r["policy"]: aggregate(r["policy"], r["suite"], r["episodes"]).rmse_deg for r in doc["runs"]}
    texts = {
        row.get_attribute("data-policy"): row.find_elements("css selector", "td")[3].text
        for row in browser.find_elements("css selector", "#suite-smoke-v4 tbody tr")
    }
    assert sorted(rmse, key=texts.get) != sorted(rmse, key=rmse.get), "the text order must differ"
    headers = browser.find_elements("css selector", "#suite-smoke-v4 thead th")
    assert len(headers) == 11
    for column, header in enumerate(headers):
        for direction in ("ascending", "descending"):
            header.find_element("css selector", "button").click()
            assert header.get_attribute("aria-sort") == direction
            # (policy id, sort key, text) of the column's cell in every row, top to bottom.
            rows = browser.execute_script(
                "return Array.from(document.querySelectorAll('#suite-smoke-v4 tbody tr')).map(r => "
                "[r.dataset.policy, r.cells[arguments[0]].getAttribute('data-value'), "
                "r.cells[arguments[0]].textContent]);",
                column,
            )
            keys = [key for _, key, _ in rows]
            descending = direction == "descending"
            if column == 1:  # policy: text
                assert keys == [None] * len(rows)
                labels = [text for _, _, text in rows]
                assert labels == sorted(labels, reverse=descending), labels
                continue
            numbers = [float(k) for k in keys if k != ""]
            assert numbers == sorted(numbers, reverse=descending), (column, direction, keys)
            assert keys[len(numbers) :] == [""] * (len(keys) - len(numbers)), "missing values sort last"
            if column == 3:  # rmse ± CI, by the mean
                assert [pid for pid, _, _ in rows] == sorted(rmse, key=rmse.get, reverse=descending)
            if column == 5:  # chattering: policy-f has none
                assert rows[-1][0] == "test:f"
    _check_clean(browser)
