"""report.html and card.html in a real headless browser (Debian's Chromium, driven by
Selenium through chromedriver): every image loads, no script error, the contents link to
the headings, and a table sorts when its column's head is clicked.

.ci/run installs Chromium where it is missing, so CI always runs these; elsewhere they are
skipped with that reason when there is no Chromium (``apt-get install chromium
chromium-driver``), and fail when CI is set and there is none.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from validation.report.html import page

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "validation" / "results"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

if not (CHROMIUM and DRIVER):
    if os.environ.get("CI"):
        pytest.fail("CI has no Chromium and chromedriver (.ci/run installs them)", pytrace=False)
    pytest.skip("no Chromium and chromedriver on this machine (apt-get install chromium chromium-driver)",
                allow_module_level=True)


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1000",
              "--allow-file-access-from-files"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield driver
    driver.quit()


def _open(driver, path: Path) -> list[dict]:
    driver.get(path.as_uri())
    return driver.get_log("browser")  # the console since the page started loading


def _broken_images(driver) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)")


def test_the_committed_report_html_is_its_markdown_and_loads_whole(browser, tmp_path):
    md = (RESULTS / "report.md").read_text()
    html = (RESULTS / "report.html").read_text()
    # The committed page is the committed report's, made by the same code.
    assert html == page(md, title="halfcar-mj validation study")
    # Every figure the results list is shown inline, where its section discusses it.
    figs = json.loads((RESULTS / "results.json").read_text())["figures"]
    for key in ("sma_psd", "crossover", "frontier", "root_loci", "rl_learning_curve", "rl_real_learning_curve"):
        assert f"](figures/{figs[key]})" in md.split("## Figures")[0], key
    errors = [e for e in _open(browser, RESULTS / "report.html") if e["level"] == "SEVERE"]
    assert errors == []
    n = browser.execute_script("return document.images.length")
    assert n >= 6 and _broken_images(browser) == []
    # The contents link to headings that exist.
    targets = browser.execute_script(
        "return Array.from(document.querySelectorAll('nav a')).map(a => a.getAttribute('href'))")
    assert len(targets) > 15
    missing = browser.execute_script(
        "return arguments[0].filter(h => !document.getElementById(decodeURIComponent(h.slice(1))))", targets)
    assert missing == []
    browser.save_screenshot(str(tmp_path / "report.png"))


def test_a_table_sorts_by_the_clicked_column(browser, tmp_path):
    text = ("# t\n\n| name | value |\n|---|---|\n| a | 3 |\n| b | 10 |\n| c | – |\n| d | −2 |\n")
    p = tmp_path / "t.html"
    p.write_text(page(text, title="t"))
    assert [e for e in _open(browser, p) if e["level"] == "SEVERE"] == []

    def column():
        return browser.execute_script(
            "return Array.from(document.querySelectorAll('tbody tr')).map(r => r.cells[1].textContent)")

    head = browser.find_elements("css selector", "th")[1]
    head.click()
    assert column() == ["−2", "3", "10", "–"]  # numbers as numbers, the dash last
    head.click()
    assert column() == ["–", "10", "3", "−2"]


def test_a_card_page_loads_whole(browser, tmp_path):
    from validation import scorecard
    from validation.tasks import Work

    card = scorecard.Card(name="tiny", classes=("C",), speeds_kmh=(40.0,), seeds=1, duration_s=1.0, events=(),
                          event_speeds_kmh=(), robustness=("latency 5 ms",), robust_seeds=1)
    rows = scorecard.gather(scorecard.submit_runs(Work(), "skyhook", card))
    base = scorecard.gather(scorecard.submit_runs(Work(), "passive", card))
    c = scorecard.card_from_rows(card, "skyhook", "designs/skyhook.json", rows, base, versions={})
    from validation.report.card import card_figure, card_markdown

    card_figure(c, None, tmp_path / "card.png")
    (tmp_path / "card.html").write_text(page(card_markdown(c, None), title="card"))
    assert [e for e in _open(browser, tmp_path / "card.html") if e["level"] == "SEVERE"] == []
    assert browser.execute_script("return document.images.length") == 1 and _broken_images(browser) == []
    browser.save_screenshot(str(tmp_path / "card_page.png"))
