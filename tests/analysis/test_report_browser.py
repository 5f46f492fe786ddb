"""The HTML report as a user sees it: opened in a real headless Chromium with the network
cut off, driven through the DevTools protocol (CDP).

The test loads a report from ``file://``, waits until every plot has rendered, and asserts
that the page logged no error (console errors, uncaught exceptions, browser log errors),
requested nothing but the file itself, and that every plotly plot holds data and drew each
of its traces as SVG. A full-page screenshot is saved to ``$DDMR_TEST_ARTIFACTS`` (default
``tests/artifacts/``) for a person to look at.

Chromium is Debian's ``chromium`` package (``.ci/run`` installs it). Without it the test is
skipped, unless ``DDMR_REQUIRE_BROWSER`` is set (as ``.ci/run`` sets it): then it fails.
"""

import base64
import json
import os
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from ddmr.analysis.report import plot_specs

ARTIFACTS = Path(os.environ.get("DDMR_TEST_ARTIFACTS", Path(__file__).resolve().parents[1] / "artifacts"))
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--disable-extensions", "--hide-scrollbars", "--mute-audio",
         # no network: every host resolves to nothing and every proxied request goes nowhere
         "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",
         "--remote-debugging-port=0", "--remote-allow-origins=*", "--window-size=1300,900"]


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("DDMR_REQUIRE_BROWSER"):
            pytest.fail("DDMR_REQUIRE_BROWSER is set but no chromium is installed (apt-get install chromium)")
        pytest.skip("no chromium installed (apt-get install chromium; DDMR_REQUIRE_BROWSER=1 makes this an error)")
    return exe


class _CDP:
    """A minimal DevTools-protocol client over one page's websocket."""

    def __init__(self, ws_url: str):
        import websocket
        self.ws = websocket.create_connection(ws_url, timeout=30, suppress_origin=True)
        self.next_id, self.events = 0, []

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps(dict(id=self.next_id, method=method, params=params)))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def evaluate(self, expression: str):
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 60.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.2)
        raise TimeoutError(f"timed out waiting for {expression}")


@pytest.fixture()
def browser(tmp_path):
    exe = _chromium()
    profile = tmp_path / "profile"
    proc = subprocess.Popen([exe, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.exists() and port_file.read_text().strip()):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"chromium did not start: {proc.stderr.read()[-2000:]}")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))    # localhost, no proxy
        targets = json.loads(opener.open(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
        page = next(t for t in targets if t["type"] == "page")
        cdp = _CDP(page["webSocketDebuggerUrl"])
        yield cdp
        cdp.ws.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _problems(events, allowed_url: str) -> list[str]:
    out = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console.error: " + " ".join(str(a.get("value", a.get("description"))) for a in p["args"]))
        elif m == "Runtime.exceptionThrown":
            out.append("exception: " + json.dumps(p["exceptionDetails"])[:500])
        elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
            out.append(f"log error: {p['entry'].get('text')} ({p['entry'].get('url')})")
        elif m == "Network.requestWillBeSent":
            url = p["request"]["url"]
            if url != allowed_url and not url.startswith("data:"):
                out.append(f"network request: {url}")
        elif m == "Network.loadingFailed":
            out.append(f"failed to load: {p.get('errorText')} (request {p.get('requestId')})")
    return out


def test_reproduction_report_renders_offline_without_errors(browser, reproduction):
    report = reproduction / "report.html"
    specs = plot_specs(report.read_text())
    url = report.resolve().as_uri()
    for domain in ("Runtime", "Log", "Network", "Page"):
        browser.call(f"{domain}.enable")
    browser.call("Emulation.setDeviceMetricsOverride", width=1300, height=900, deviceScaleFactor=1, mobile=False)
    browser.call("Page.navigate", url=url)
    n = browser.wait_for("document.body && document.body.dataset.plotsRendered")
    assert int(n) == len(specs) == 6
    drawn = browser.evaluate("""Array.from(document.querySelectorAll('.js-plotly-plot')).map(d => ({
        id: d.id, data: d.data.length, traces: d.querySelectorAll('.scatterlayer .trace').length,
        paths: Array.from(d.querySelectorAll('.scatterlayer .trace path.js-line'))
                    .filter(p => (p.getAttribute('d') || '').length > 20).length}))""")
    assert sorted(d["id"] for d in drawn) == sorted(f"plot-{k}" for k in specs)
    for d in drawn:
        spec = specs[d["id"].removeprefix("plot-")]
        lines = sum(1 for t in spec["data"] if t.get("mode") == "lines")
        assert d["data"] == len(spec["data"]) > 0, d
        assert d["traces"] == len(spec["data"]), d          # every trace has its SVG group
        assert d["paths"] == lines, d                       # and every line trace drew a line
    assert browser.evaluate("document.querySelectorAll('#claims tr').length") == 6   # header + 5 claims
    assert browser.evaluate("document.querySelectorAll('#metrics td.best').length") > 10
    # full-page screenshot for a person to look at
    height = browser.evaluate("document.documentElement.scrollHeight")
    browser.call("Emulation.setDeviceMetricsOverride", width=1300, height=int(height), deviceScaleFactor=1,
                 mobile=False)
    time.sleep(1.0)          # the responsive plots re-lay out to the new viewport
    shot = browser.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / "report_reproduction.png"
    path.write_bytes(base64.b64decode(shot["data"]))
    print(f"screenshot: {path}")
    assert path.stat().st_size > 50_000
    assert _problems(browser.events, url) == []
