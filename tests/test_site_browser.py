"""The static site in a real browser: headless Chromium (the system's, Debian's package) opens
the generated site from disk, sorts the headline by a column, filters, follows a cell's link
to its dataset page and checks what it shows; a screenshot of each page type is written to
``tests/artifacts/`` (git-ignored).  Without Chromium, chromedriver or selenium the test skips,
unless ``SMCBENCH_REQUIRE_BROWSER=1`` (set by ``.ci/run``) makes that a failure."""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

from smcbench.leaderboard import board, load_records
from smcbench.site import build_site, method_page

from conftest import ROOT

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
ARTIFACTS = ROOT / "tests" / "artifacts"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--window-size=1400,1000")


def _missing() -> str | None:
    for path in (CHROMIUM, CHROMEDRIVER):
        if not os.access(path, os.X_OK):
            return f"{path} not found (apt-get install -y chromium chromium-driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium not installed (pip install -e '.[test]')"
    return None


def _require_browser() -> None:
    """Skip without a browser, or fail when ``SMCBENCH_REQUIRE_BROWSER=1`` asks for one."""
    why = _missing()
    if why:
        if os.environ.get("SMCBENCH_REQUIRE_BROWSER") == "1":
            pytest.fail(f"SMCBENCH_REQUIRE_BROWSER=1 but {why}")
        pytest.skip(why)


def test_a_missing_browser_skips_unless_ci_requires_it(monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", "/nonexistent/chromium")
    monkeypatch.delenv("SMCBENCH_REQUIRE_BROWSER", raising=False)
    with pytest.raises(pytest.skip.Exception, match="/nonexistent/chromium not found"):
        _require_browser()
    monkeypatch.setenv("SMCBENCH_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception, match="SMCBENCH_REQUIRE_BROWSER=1 but "
                                                    "/nonexistent/chromium not found"):
        _require_browser()


@pytest.fixture(scope="module")
def browser():
    _require_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    profile = tempfile.mkdtemp(prefix="smcbench-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in FLAGS + (f"--user-data-dir={profile}",):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "site"
    # the published records, but for StickyHMM's public objects runs: one row then misses a
    # headline value, which must sort last whichever way the column is sorted
    records = [rec for _, rec in load_records(ROOT / "results")
               if not (rec["method"]["label"] == "StickyHMM" and rec["dataset"]["name"] == "objects"
                       and rec["dataset"].get("private_seed") is None)]
    build_site(records, out, ROOT / "docs")
    return out


def _column(driver, table_id: str, column: int) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.getElementById(arguments[0]).tBodies[0].rows)"
        ".filter(r => r.offsetParent !== null)"
        ".map(r => r.cells[arguments[1]].textContent.trim());", table_id, column)


def _shot(driver, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"site-{name}.png"
    assert driver.save_screenshot(str(path)), path
    return path


def _lead(text: str) -> float:
    return float(text.split(" ")[0])


def test_the_site_sorts_filters_and_links_in_a_real_browser(browser, site):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select, WebDriverWait
    d = browser
    d.get((site / "index.html").as_uri())
    assert d.title == "smcbench leaderboard"
    assert d.find_element(By.CSS_SELECTOR, "h1").text == "smcbench leaderboard"
    head = d.find_elements(By.CSS_SELECTOR, "#headline-table thead th")
    assert head[1].text.split() == ["wall", "ARI"]
    before = _column(d, "headline-table", 0)
    assert before[:3] == ["spectral", "markov", "modularity"]    # the leaderboard's order
    _shot(d, "leaderboard")

    head[1].find_element(By.TAG_NAME, "button").click()          # wall ARI, high to low
    names, scores = _column(d, "headline-table", 0), _column(d, "headline-table", 1)
    assert head[1].get_attribute("aria-sort") == "descending"
    wall = [_lead(s) for s in scores if s != "–"]
    assert wall == sorted(wall, reverse=True) and names != before
    assert names[0].startswith("@truth") and names[1].startswith("StickyHMM")
    head[1].find_element(By.TAG_NAME, "button").click()          # again: low to high
    wall = [_lead(s) for s in _column(d, "headline-table", 1) if s != "–"]
    assert wall == sorted(wall) and head[1].get_attribute("aria-sort") == "ascending"
    assert head[2].get_attribute("aria-sort") is None
    head[2].find_element(By.TAG_NAME, "button").click()          # objects: one StickyHMM row has none
    objects, names = _column(d, "headline-table", 2), _column(d, "headline-table", 0)
    missing = [i for i, v in enumerate(objects) if v == "–"]
    assert missing and missing == list(range(len(objects) - len(missing), len(objects)))
    assert "StickyHMM" in [names[i] for i in missing]            # a missing value sorts last
    assert head[1].get_attribute("aria-sort") is None
    head[0].find_element(By.TAG_NAME, "button").click()          # by name, A to Z
    names = _column(d, "headline-table", 0)
    assert names == sorted(names, key=str.lower) or names == sorted(names)

    refs = d.find_element(By.ID, "filter-references")
    refs.click()                                                 # hide the reference rows
    shown = _column(d, "headline-table", 0)
    recs = [r for _, r in load_records(ROOT / "results")]
    verified = board(recs)[0]
    # one row per method and kind of record: a verified (signed private-seed) row apart
    methods = {r["method"]["label"] + (" ✓ verified" if verified(r) else "") for r in recs
               if not r["method"]["name"].startswith("@")}
    assert sorted(shown) == sorted(methods) and {"spectral", "StickyHMM"} <= set(shown)
    refs.click()
    Select(d.find_element(By.ID, "filter-track")).select_by_value("unknown-k")
    visible = [s.get_attribute("data-track") for s in
               d.find_elements(By.CSS_SELECTOR, "section.table-section") if s.is_displayed()]
    assert visible and set(visible) == {"unknown-k"}
    assert [h.text.split()[0] for h in head if h.is_displayed()][1:] == ["wall-unknown-k"]
    Select(d.find_element(By.ID, "filter-track")).select_by_value("")

    d.find_element(By.CSS_SELECTOR, "#headline-table tbody tr:first-child a.method")
    cell = next(r for r in d.find_elements(By.CSS_SELECTOR, "#headline-table tbody tr")
                if r.find_element(By.TAG_NAME, "th").text == "spectral")
    link = cell.find_elements(By.TAG_NAME, "td")[0].find_element(By.TAG_NAME, "a")
    value = link.text
    link.click()                                                 # to its per-seed values
    assert d.current_url.split("#")[0] == (site / "datasets" / "wall.html").as_uri()
    assert d.find_element(By.CSS_SELECTOR, "h1").text.startswith("wall v")
    anchor = d.current_url.split("#")[1]
    row = d.find_element(By.ID, anchor)
    assert row.is_displayed() and "spectral" in row.text and value.rstrip(" ◆") in row.text
    n_seeds = len({r["seed"] for _, r in load_records(ROOT / "results")
                   if r["dataset"]["name"] == "wall" and r["method"]["name"] == "spectral"})
    assert len(row.find_elements(By.TAG_NAME, "td")) == 1 + n_seeds + 1   # rank, seeds, mean
    cert = d.find_element(By.CSS_SELECTOR, "#certification h2").text
    assert cert == "Certification: certified"
    # the figures load lazily (loading="lazy") and lie some 2,000 px above the row the link
    # scrolled to; how far off screen Chromium starts a lazy load differs between machines, so
    # each figure is scrolled into view and must then load (a missing or undecodable file
    # completes with width 0, as the last, deliberately broken one shows)
    figures = d.find_elements(By.CSS_SELECTOR, "#figures img")
    assert figures
    loaded = lambda img: (WebDriverWait(d, 20).until(                   # noqa: E731
        lambda _: d.execute_script("return arguments[0].complete", img))
        and d.execute_script("return arguments[0].naturalWidth", img) > 0)
    for img in figures:
        d.execute_script("arguments[0].scrollIntoView({block: 'center'})", img)
        assert loaded(img), img.get_attribute("src")
    d.execute_script("arguments[0].src = arguments[0].src.replace('.png', '-missing.png')",
                     figures[-1])
    assert not loaded(figures[-1])
    d.execute_script("arguments[0].src = arguments[0].src.replace('-missing.png', '.png')",
                     figures[-1])
    assert loaded(figures[-1])
    d.set_window_size(1400, 1700)
    d.execute_script("window.scrollTo(0, 0)")
    _shot(d, "dataset")
    d.set_window_size(1400, 1000)

    d.get((site / "datasets" / "objects.html").as_uri())
    from smcbench.certification import mark
    want = mark(board([r for _, r in load_records(ROOT / "results")])[2]["objects"])
    assert want in d.find_element(By.CSS_SELECTOR, "#certification h2").text
    d.get((site / method_page("spectral")).as_uri())
    assert d.find_element(By.CSS_SELECTOR, "h1").text == "spectral"
    assert "code SHA-256" in d.find_element(By.CSS_SELECTOR, "dl.facts").text
    assert len(_column(d, "method-runs", 0)) == len([
        1 for _, r in load_records(ROOT / "results") if r["method"]["name"] == "spectral"])
    _shot(d, "method")

    d.get((site / "index.html").as_uri())                        # What solves what, and its figure
    solves = d.find_element(By.ID, "what-solves")
    img = solves.find_element(By.TAG_NAME, "img")
    d.execute_script("arguments[0].scrollIntoView({block: 'center'})", img)
    assert loaded(img), img.get_attribute("src")
    sweep = _column(d, "sweep-solves-table", 0)
    assert sweep[:2] == ["best paper baseline", "ceiling"] and "StickyHMM" in sweep
    d.execute_script("arguments[0].scrollIntoView()", solves)
    _shot(d, "what-solves")
