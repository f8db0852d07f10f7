"""The HTML report in a real browser: headless Chromium (Selenium WebDriver)
loads ``index.html`` of a smoke run over HTTP on localhost and checks that
every figure decoded (natural width > 0), the claims table is there, and the
page logged no console errors; a screenshot is kept in the test's folder.

Chromium and its driver come from the operating system's packages
(``apt-get install chromium chromium-driver``); ``.ci/run`` installs them
and sets ``CASGEAR_REQUIRE_BROWSER=1``, so in CI this test cannot be skipped.
"""
from __future__ import annotations

import functools
import http.server
import os
import shutil
import threading
from pathlib import Path

import pytest

#: One xdist worker runs every test of the session's reproduce smoke run (conftest.smoke_report).
pytestmark = pytest.mark.xdist_group("smoke_report")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def server(smoke_report):
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(smoke_report))

    class Quiet(handler.func):  # no request log on stderr
        def log_message(self, *a):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(smoke_report)))
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture(scope="module")
def browser():
    if not (CHROMIUM and DRIVER):
        if os.environ.get("CASGEAR_REQUIRE_BROWSER"):
            pytest.fail("CASGEAR_REQUIRE_BROWSER is set but chromium/chromedriver are not installed")
        pytest.skip("chromium and chromedriver not installed (apt-get install chromium chromium-driver; "
                    ".ci/run installs them and requires this test)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--disable-dev-shm-usage", "--window-size=1400,2000"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    drv.set_page_load_timeout(240)
    yield drv
    drv.quit()


@pytest.mark.slow
def test_index_loads_every_figure_without_console_errors(server, browser, smoke_report, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(f"{server}/index.html")
    WebDriverWait(browser, 240).until(lambda d: d.execute_script("return document.readyState === 'complete'"))
    # the figures load lazily, as a reader scrolls: scroll each into view; an image the browser skipped
    # while it scrolled past (a busy machine) is scrolled to again until every one has loaded
    for i in range(browser.execute_script("return document.images.length")):
        browser.execute_script(f"document.images[{i}].scrollIntoView()")
    WebDriverWait(browser, 240, poll_frequency=1).until(lambda d: d.execute_script(
        "const late = Array.from(document.images).filter(i => !i.complete);"
        "if (late.length) late[0].scrollIntoView();"
        "return late.length === 0"))
    imgs = browser.execute_script(
        "return Array.from(document.images).map(i => [i.getAttribute('src'), i.naturalWidth, i.naturalHeight])")
    pngs = sorted(p.relative_to(smoke_report).as_posix() for p in (smoke_report / "figures").glob("*.png"))
    assert sorted(src for src, _, _ in imgs) == pngs  # every figure file is on the page, nothing else
    broken = [src for src, w, h in imgs if not (w > 0 and h > 0)]
    assert not broken, f"figures that did not decode: {broken}"
    # the claims table: a heading and one row per claim
    assert browser.find_element(By.ID, "claims").text
    rows = browser.execute_script(
        "const h = document.getElementById('claims'); let t = h.nextElementSibling;"
        "while (t && t.tagName !== 'TABLE') t = t.nextElementSibling;"
        "return t ? t.querySelectorAll('tbody tr, tr').length : 0")
    assert rows > 10
    errors = [e for e in browser.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, errors
    shot = tmp_path / "index.png"
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
