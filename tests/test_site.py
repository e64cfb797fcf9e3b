"""The leaderboard site, rendered from a small results folder made here (fast methods at the
smoke profile on two systems, reconstructions saved for all but one of them, two ablation
labels), checked as files and then opened in headless Chromium.

The browser tests are skipped, not failed, where Chromium, its driver or selenium is
missing (CI installs them: Debian's chromium and chromium-driver, the 'test' extra). They
open every page at 1280 x 900 and 400 x 900 (a phone: mobile emulation, so the viewport
meta is what sets the width), fail on a console error, a local link or image that does not
resolve, an image that did not decode, or a page wider than a phone's screen, and save a
screenshot of each into $PIDM_BENCH_SCREENSHOTS (default site-screenshots/ at the
repository root, not committed).
"""

from __future__ import annotations

import os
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

# one worker runs this module: its module fixtures are built once (pytest-xdist loadgroup)
pytestmark = pytest.mark.xdist_group("site")

REPO = Path(__file__).resolve().parents[1]
SYSTEMS = ["lorenz63", "rossler"]
SAVED = ["linear-interp", "cubic-spline", "enkf-aug"]  # with --save-reconstructions
UNSAVED = "enks"  # without: its pages say how to save them
WIDTHS = {"desktop": 1280, "phone": 400}
HEIGHT = 900


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    results = tmp_path_factory.mktemp("results")
    common = {"systems": SYSTEMS, "profile": "smoke", "results_dir": results, "progress": False}
    for method in [*SAVED, UNSAVED]:
        pidm_bench.evaluate(method, trials=4, save_reconstructions=method in SAVED, **common)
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


def _open(driver, page: Path, width: int) -> None:
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": width, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": width < 600},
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
    column = "return [...document.querySelectorAll('tbody td')].map(td => td.textContent)"
    direction = "return document.querySelector('th').getAttribute('aria-sort')"
    header.click()
    ascending = ["p<0.001", "[0.1, 0.2]", "n.s.", "1.23 ± 0.4", "3 failed", "12.5 (2 failed)", "text", "—"]
    assert browser.execute_script(column) == ascending
    assert browser.execute_script(direction) == "ascending"
    header.click()
    descending = ["12.5 (2 failed)", "3 failed", "1.23 ± 0.4", "n.s.", "[0.1, 0.2]", "p<0.001", "text", "—"]
    assert browser.execute_script(column) == descending
    assert browser.execute_script(direction) == "descending"
