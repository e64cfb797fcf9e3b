"""The leaderboard site, rendered from a small results folder made here (fast methods at the
smoke profile on two systems, reconstructions saved for all but one of them, two ablation
labels), checked as files and then opened in headless Chromium.

The browser tests are skipped, not failed, where Chromium, its driver or selenium is
missing (CI installs them: Debian's chromium and chromium-driver, the 'test' extra). They
open every page at 1280 x 900 and 400 x 900 (a phone: mobile emulation, so the viewport
meta is what sets the width), fail on a console error, a local link or image that does not
resolve, an image that did not decode or is shrunk on a phone, or a page wider than a
phone's screen, and save a screenshot of each into $PIDM_BENCH_SCREENSHOTS (default
site-screenshots/ at the repository root, not committed). Then: the index's tally above the
fold (1280 x 800 and 400 x 800, screenshots index-fold-*.png) and dark mode, a header row
and first column that stay pinned while a table scrolls, and filters that change the
visible rows.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
import time
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

import pidm_bench
from pidm_bench.core.errors import BenchError
from pidm_bench.render.formats import cell_number, write_index, write_table
from pidm_bench.render.publish import write_leaderboard
from pidm_bench.render.reproduction import write_reproduction
from pidm_bench.render.site import figures
from pidm_bench.render.site.build import write_site
from pidm_bench.render.tables import write_tables
from pidm_bench.systems import get_system

# one worker runs this module: its module fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("site")

REPO = Path(__file__).resolve().parents[1]
SYSTEMS = ["lorenz63", "rossler"]
SAVED = ["linear-interp", "cubic-spline", "enkf-aug"]  # with --save-reconstructions
UNSAVED = "enks"  # without: its pages say how to save them
PREMISE_SYSTEM = "hindmarsh_rose"
WIDTHS = {"desktop": 1280, "phone": 400}
HEIGHT = 900
FOLD = 800  # what a laptop shows before scrolling: the index's answer must fit in it


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    results = tmp_path_factory.mktemp("results")
    common = {"systems": SYSTEMS, "profile": "smoke", "results_dir": results, "progress": False}
    for method in [*SAVED, UNSAVED]:
        pidm_bench.evaluate(method, trials=4, save_reconstructions=method in SAVED, **common)
    for method in ("linear-interp", UNSAVED, "pidm-dp"):  # the premise suite: one of its conditions
        pidm_bench.evaluate(method, trials=3, **{**common, "systems": [PREMISE_SYSTEM], "splits": "id"})
    for lam in (0, 1):  # two ablation labels: enough to draw the curve
        label = f"linear-interp@lambda={lam}"
        pidm_bench.evaluate(
            "linear-interp",
            splits="id",
            trials=3,
            label=label,
            **{**common, "results_dir": results / "ablation"},
        )
    out = tmp_path_factory.mktemp("site")
    for render in (write_tables, write_reproduction):  # as the CLI does: each render, then the index
        render(results, "smoke", out)
        write_index(out)
    write_leaderboard(results, "smoke", out, reference="linear-interp")
    write_index(out)
    return out


def _pages(site: Path) -> list[Path]:
    return sorted(site.rglob("*.html"))


class _Refs(HTMLParser):
    """The links (a href) and resources (img src, link href, script src) of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.resources: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])
        elif tag in ("img", "script") and a.get("src"):
            self.resources.append(a["src"])
        elif tag == "link" and a.get("href"):
            self.resources.append(a["href"])


def _refs(page: Path) -> _Refs:
    parser = _Refs()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def _local(ref: str) -> bool:
    return not ref.startswith(("data:", "#", "http:", "https:", "mailto:"))


def test_the_site_has_every_page(site: Path) -> None:
    names = {p.relative_to(site).as_posix() for p in _pages(site)}
    expected = {"index.html", "leaderboard.html", "leaderboard_conditions.html", "leaderboard_cost.html"}
    expected |= {f"systems/{s}.html" for s in SYSTEMS}
    expected |= {f"methods/{m}.html" for m in [*SAVED, UNSAVED]}
    expected |= {"reproduction.html", "tables/grand_summary.html"}
    assert expected <= names
    index = _refs(site / "index.html").links
    assert names - {"index.html"} <= set(index), "the index links to every page"
    for stem in ("leaderboard", "leaderboard_conditions", "leaderboard_cost"):
        assert (site / f"{stem}.md").is_file() and (site / f"{stem}.tex").is_file()


def test_the_premise_suite_has_its_own_page_ranks_and_system_page(site: Path) -> None:
    names = {p.relative_to(site).as_posix() for p in _pages(site)}
    assert {"leaderboard_premise.html", f"systems/{PREMISE_SYSTEM}.html"} <= names
    premise = (site / "leaderboard_premise.md").read_text(encoding="utf-8")
    assert f"{PREMISE_SYSTEM} id" in premise and "overall mean rank" in premise
    # the paper's suite keeps its own tables and ranks: no premise condition enters them
    for stem in ("leaderboard", "leaderboard_conditions", "leaderboard_crps"):
        assert PREMISE_SYSTEM not in (site / f"{stem}.md").read_text(encoding="utf-8")
    assert 'href="leaderboard_premise.html"' in (site / "leaderboard.html").read_text(encoding="utf-8")


def test_the_index_grades_the_claims_on_the_records_the_report_reads(site: Path) -> None:
    """Both suites' records: pidm-dp ran only on a premise system here, so a verdict read from
    the paper's suite alone would leave its premise-true rows untestable."""
    data = json.loads((site / "site.json").read_text(encoding="utf-8"))
    index = "; ".join(f"{t['label']}: {t['n']}" for t in data["headline"]["tally"])
    report = (site / "reproduction.md").read_text(encoding="utf-8")
    assert index in report


def test_every_page_links_home_and_every_local_reference_resolves(site: Path) -> None:
    for page in _pages(site):
        refs = _refs(page)
        home = [h for h in refs.links if (page.parent / h).resolve() == (site / "index.html").resolve()]
        assert home, f"{page.name} has no link home"
        for ref in [*refs.links, *refs.resources]:
            if _local(ref):
                target = (page.parent / unquote(ref.split("#")[0])).resolve()
                assert target.is_file(), f"{page.relative_to(site)}: {ref} does not resolve"
        assert 'name="viewport"' in page.read_text(encoding="utf-8")


def test_every_figure_is_an_svg_that_parses(site: Path) -> None:
    svgs = sorted((site / "figures").glob("*.svg"))
    kinds = {p.stem.split("-")[0] for p in svgs}
    assert {"accuracy", "ablation", "box", "lyapunov", "trial", "gap", "estimates"} <= kinds
    for path in svgs:
        assert ET.parse(path).getroot().tag == "{http://www.w3.org/2000/svg}svg", path.name
    assert not list(site.rglob("*.png")), "figures are SVG"


class _Nav(HTMLParser):
    """The links of a page's navigation bar, and those of the index's list of every page."""

    def __init__(self) -> None:
        super().__init__()
        self.bar: list[str] = []
        self.listed: list[str] = []
        self._in: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag in ("nav", "section"):
            self._in.append("bar" if "bar" in (a.get("class") or "") else a.get("id") or "")
        elif tag == "a" and a.get("href") and self._in:
            if self._in[-1] == "bar":
                self.bar.append(a["href"])
            elif "pages" in self._in:
                self.listed.append(a["href"])

    def handle_endtag(self, tag: str) -> None:
        if tag in ("nav", "section") and self._in:
            self._in.pop()


def _nav(page: Path) -> _Nav:
    parser = _Nav()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def test_every_page_is_reachable_from_every_navigation_bar(site: Path) -> None:
    pages = {p.resolve() for p in _pages(site)}
    listed = {(site / h.split("#")[0]).resolve() for h in _nav(site / "index.html").listed}
    assert pages - {(site / "index.html").resolve()} <= listed, "the index's list holds every page"
    for page in _pages(site):
        bar = {(page.parent / h.split("#")[0]).resolve() for h in _nav(page).bar}
        assert (site / "index.html").resolve() in bar, f"{page.name}: no bar, or no link home in it"
        assert bar <= pages, f"{page.name}: its bar links a page that is not there"
        # the bar's pages and, through the index, every page: at most two clicks away
        assert bar | listed >= pages - {page.resolve()}
    leaderboard = {h.split("#")[0] for h in _nav(site / "leaderboard.html").bar}
    assert {"leaderboard_conditions.html", "leaderboard_cost.html", "reproduction.html"} <= leaderboard, (
        "pages written after this one are in its bar too (write_index renews every bar)"
    )


def test_the_index_answers_first(site: Path) -> None:
    """The headline (the best method without the truth, the graded tally, each grade with
    its colour and icon), the legend and the downloads, from the records."""
    import json

    from pidm_bench.render.grading import TONE
    from pidm_bench.render.leaderboard import FLOOR_MARK, ORACLE_MARK, TIE_MARK
    from pidm_bench.render.site.front import ICONS

    data = json.loads((site / "site.json").read_text(encoding="utf-8"))
    text = (site / "index.html").read_text(encoding="utf-8")
    head = data["headline"]
    assert head["winner"]["name"] != UNSAVED, "the best without the truth is not the oracle"
    assert head["winner"]["name"] in SAVED and UNSAVED in head["oracles"]
    assert sum(t["n"] for t in head["tally"]) == head["claims"] > 0
    for t in head["tally"]:
        assert t["tone"] == TONE[t["label"]] and t["icon"] == ICONS[t["label"]]
        assert f'class="tone-{t["tone"]}"' in text and f"{t['n']} {t['label']}" in text
    assert text.index('id="headline"') < text.index('id="leaderboard"'), "the headline comes first"
    for mark in (ORACLE_MARK, FLOOR_MARK, TIE_MARK, " ✗"):
        assert f"<dt>{mark.strip()}</dt>" in text, f"the legend has {mark.strip()}"
    for download in ("trials.csv", "leaderboard_stats.csv", "site.json"):
        assert f'href="{download}"' in text
    import pandas as pd

    trials = pd.read_csv(site / "trials.csv")
    assert len(trials) == 4 * 4 * len(SYSTEMS) * 2 and {"method", "trial", "m.rmse"} <= set(trials.columns)
    assert (site / "figures" / "critical-difference.svg").is_file() and "Nemenyi" in text
    from pidm_bench.render.site.leaderboard import TIE_HEADER

    summary = next(
        b["table"]
        for s in data["sections"]
        if s["key"] == "leaderboard"
        for b in s["blocks"]
        if b["kind"] == "table"
    )
    ties = [row[summary["headers"].index(TIE_HEADER)]["text"] for row in summary["cells"]]
    assert ties[0].startswith("a") and all(re.fullmatch(r"[a-z]+", t) for t in ties)
    assert "commit " in text and "@software{pidm_bench" in text


def test_long_pages_have_contents(site: Path) -> None:
    for name in ("reproduction.html", "grid.html", "systems/lorenz63.html"):
        text = (site / name).read_text(encoding="utf-8")
        toc = re.search(r'<nav class="toc".*?</nav>', text, re.S)
        assert toc, f"{name} has no contents"
        anchors = re.findall(r'href="#([^"]+)"', toc.group(0))
        assert len(anchors) >= 3 and all(f'id="{a}"' in text for a in anchors), name


def test_every_image_has_its_size(site: Path) -> None:
    """Width and height on every image, from its SVG: the page keeps its place while it loads."""
    for page in _pages(site):
        for tag in re.findall(r"<img [^>]*>", page.read_text(encoding="utf-8")):
            assert re.search(r'width="[1-9]\d*" height="[1-9]\d*"', tag), f"{page.name}: {tag}"


def test_unsaved_reconstructions_are_named_with_the_command_that_saves_them(site: Path) -> None:
    text = (site / "systems" / "lorenz63.html").read_text(encoding="utf-8")
    assert f"The reconstructions of {UNSAVED} on lorenz63 id were not saved" in text
    assert "--save-reconstructions" in text


@pytest.mark.parametrize(
    ("cell", "number"),
    [
        ("1.23 ± 0.4", 1.23),
        ("1.2340 ± 0.5000 ▽ (2✗, 3 failed)", 1.234),
        ("[0.1, 0.2]", 0.1),
        ("p<0.001", 0.001),
        ("p=0.029", 0.029),
        ("n.s.", 1.0),
        ("3 failed", 3.0),
        ("8/10", 8.0),
        ("-0.05 (0.541)", -0.05),
        ("1e-3", 0.001),
        ("—", None),
        ("n/a", None),
        ("lorenz63 id", None),
        ("pidm-dp", None),
    ],
)
def test_cell_numbers(cell: str, number: float | None) -> None:
    assert cell_number(cell) == number


def test_the_best_value_of_a_column_is_bold(site: Path) -> None:
    text = (site / "leaderboard_conditions.html").read_text(encoding="utf-8")
    assert text.count("<strong>") >= 2 * len(SYSTEMS)  # at least the best mean and median per condition


def test_without_matplotlib_the_site_says_how_to_get_it(site: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures.pyplot.cache_clear()
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    try:
        with pytest.raises(BenchError, match="pip install matplotlib") as raised:
            write_site(site / "none", "smoke", site / "none")
        assert "\n" not in str(raised.value)
    finally:
        figures.pyplot.cache_clear()


# In the browser

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory):
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    if not CHROMIUM or not CHROMEDRIVER:
        pytest.skip("chromium or chromedriver is not installed (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--hide-scrollbars",
        f"--user-data-dir={tmp_path_factory.mktemp('chromium')}",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=webdriver.ChromeService(executable_path=CHROMEDRIVER))
    yield driver
    driver.quit()


def _open(driver, page: Path, width: int, height: int = HEIGHT) -> None:
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": width < 600},
    )
    driver.get(page.as_uri())
    deadline = time.monotonic() + 30
    while driver.execute_script(
        "return document.readyState !== 'complete' || [...document.images].some(i => !i.complete)"
    ):
        assert time.monotonic() < deadline, f"{page.name} did not finish loading"
        time.sleep(0.05)


_BROKEN = """
return [...document.images].filter(i => i.naturalWidth === 0).map(i => i.getAttribute('src'))
  .concat([...document.querySelectorAll('a[href^="#"]')].map(a => a.getAttribute('href'))
  .filter(h => h.length > 1 && !document.getElementById(h.slice(1))))
"""
_REFERENCES = """
return [...document.querySelectorAll('a[href], link[href]')].map(e => e.href)
  .concat([...document.querySelectorAll('img[src], script[src]')].map(e => e.src))
"""


def test_every_page_in_the_browser(site: Path, browser) -> None:
    folder = Path(os.environ.get("PIDM_BENCH_SCREENSHOTS") or REPO / "site-screenshots")
    folder.mkdir(parents=True, exist_ok=True)
    problems = []
    for page in _pages(site):
        name = page.relative_to(site).as_posix()
        for kind, width in WIDTHS.items():
            _open(browser, page, width)
            errors = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
            problems += [f"{name} at {width}px: console error {e}" for e in errors]
            problems += [f"{name}: broken image or anchor {b}" for b in browser.execute_script(_BROKEN)]
            for url in browser.execute_script(_REFERENCES):
                parsed = urlparse(url)
                if parsed.scheme == "file" and not Path(unquote(parsed.path)).is_file():
                    problems.append(f"{name}: {url} does not resolve")
            if (
                width < 600
            ):  # a figure keeps its own size on a phone (its box scrolls): its text stays legible
                shrunk = browser.execute_script(
                    "return [...document.images].filter(i => i.width < 0.95 * i.naturalWidth)"
                    ".map(i => i.getAttribute('src'))"
                )
                problems += [f"{name} at {width}px: {src} is shrunk, its text too small" for src in shrunk]
            scroll, inner = browser.execute_script(
                "return [document.documentElement.scrollWidth, window.innerWidth]"
            )
            if scroll > inner + 1:
                problems.append(f"{name} at {width}px is {scroll}px wide: it scrolls sideways")
            browser.save_screenshot(str(folder / f"{name.replace('/', '_')[:-5]}-{kind}.png"))
    assert not problems, "\n".join(problems)


def test_clicking_a_header_sorts_numbers_both_ways(tmp_path: Path, browser) -> None:
    cells = ["1.23 ± 0.4", "[0.1, 0.2]", "p<0.001", "3 failed", "—", "12.5 (2 failed)", "n.s.", "text"]
    write_table(tmp_path, "sorting", "sorting", ["value"], [[c] for c in cells])
    write_index(tmp_path)
    _open(browser, tmp_path / "sorting.html", WIDTHS["desktop"])
    header = browser.find_element("css selector", "th button")
    column = "return [...document.querySelectorAll('tbody tr > :first-child')].map(c => c.textContent)"
    direction = "return document.querySelector('th').getAttribute('aria-sort')"
    header.click()
    ascending = ["p<0.001", "[0.1, 0.2]", "n.s.", "1.23 ± 0.4", "3 failed", "12.5 (2 failed)", "text", "—"]
    assert browser.execute_script(column) == ascending
    assert browser.execute_script(direction) == "ascending"
    header.click()
    descending = ["12.5 (2 failed)", "3 failed", "1.23 ± 0.4", "n.s.", "[0.1, 0.2]", "p<0.001", "text", "—"]
    assert browser.execute_script(column) == descending
    assert browser.execute_script(direction) == "descending"


def _visible_rows(driver) -> int:
    return driver.execute_script(
        "return [...document.querySelectorAll('tbody tr')].filter(r => !r.hidden).length"
    )


def test_the_index_answers_above_the_fold(site: Path, browser) -> None:
    folder = Path(os.environ.get("PIDM_BENCH_SCREENSHOTS") or REPO / "site-screenshots")
    folder.mkdir(parents=True, exist_ok=True)
    for kind, width in WIDTHS.items():
        _open(browser, site / "index.html", width, height=FOLD)
        bottom, scroll = browser.execute_script(
            "return [document.querySelector('ul.tally').getBoundingClientRect().bottom,"
            " document.documentElement.scrollWidth]"
        )
        assert bottom <= FOLD, f"at {width}px the verdict's tally ends at {bottom}px, below the fold"
        assert scroll <= width + 1, f"at {width}px the index scrolls sideways"
        browser.save_screenshot(str(folder / f"index-fold-{kind}.png"))
    browser.execute_cdp_cmd(
        "Emulation.setEmulatedMedia", {"features": [{"name": "prefers-color-scheme", "value": "dark"}]}
    )
    try:
        _open(browser, site / "index.html", WIDTHS["desktop"], height=FOLD)
        background = browser.execute_script("return getComputedStyle(document.body).backgroundColor")
        browser.save_screenshot(str(folder / "index-fold-dark.png"))
    finally:
        browser.execute_cdp_cmd("Emulation.setEmulatedMedia", {"features": []})
    red, green, blue = (int(v) for v in re.findall(r"\d+", background)[:3])
    assert max(red, green, blue) < 64, f"dark mode: the page's background is {background}"


def test_header_row_and_first_column_stay_pinned(tmp_path: Path, browser) -> None:
    headers = ["method", *[f"column {i}" for i in range(20)]]
    rows = [[f"method-{r}", *[f"{r * i:.3f} ± 0.100" for i in range(20)]] for r in range(80)]
    write_table(tmp_path, "wide", "wide", headers, rows)
    write_index(tmp_path)
    _open(browser, tmp_path / "wide.html", WIDTHS["phone"])
    box = "document.querySelector('.table-scroll')"
    before = browser.execute_script(f"return {box}.getBoundingClientRect().top")
    browser.execute_script(f"{box}.scrollTop = 600; {box}.scrollLeft = 900")
    header, first, frame, page = browser.execute_script(
        f"""const b = {box}.getBoundingClientRect();
        return [document.querySelector('thead th:nth-child(3)').getBoundingClientRect().top,
                document.querySelector('tbody tr:nth-child(40) th').getBoundingClientRect().left,
                [b.top, b.left], document.documentElement.scrollWidth]"""
    )
    assert browser.execute_script(f"return {box}.scrollTop") > 0, "the table scrolls in its box"
    assert abs(header - frame[0]) <= 2 and frame[0] == before, "the header row stays on top"
    assert abs(first - frame[1]) <= 2, "the first column stays at the left"
    assert page <= WIDTHS["phone"] + 1


def test_filters_change_the_visible_rows(site: Path, browser) -> None:
    _open(browser, site / "index.html", WIDTHS["desktop"])
    shown = _visible_rows(browser)
    oracles = browser.execute_script("return document.querySelectorAll('tr[data-oracle=\"1\"]').length")
    assert oracles > 0
    browser.find_element("css selector", "form.filters input[name='hide-oracles']").click()
    assert _visible_rows(browser) == shown - oracles
    names = (
        "return [...document.querySelectorAll('tbody tr')].filter(r => !r.hidden)"
        ".map(r => r.cells[0].textContent)"
    )
    assert not [n for n in browser.execute_script(names) if n.startswith(UNSAVED + " ")]
    other = get_system(SYSTEMS[1]).title
    hidden = (
        "return [...document.querySelectorAll('th[data-system]')].filter(c => c.hidden)"
        ".map(c => c.dataset.system)"
    )
    assert not browser.execute_script(hidden)
    select = browser.find_element("css selector", "form.filters select[name='system']")
    select.find_element("css selector", f"option[value='{get_system(SYSTEMS[0]).title}']").click()
    assert set(browser.execute_script(hidden)) == {other}, "the other system's columns are hidden"
    browser.find_element("css selector", "form.filters input[name='hide-oracles']").click()
    assert _visible_rows(browser) == shown
