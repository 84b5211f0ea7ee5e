"""Opens the built site in headless Chromium and fails on what a reader would see broken.

    python scripts/docs_browser_check.py [SITE_DIR] [SHOTS_DIR]

Serves SITE_DIR (default `site`) with `python -m http.server` on 127.0.0.1, starts
`chromium --headless` with the DevTools protocol on 127.0.0.1 (driven through
websocket-client), every host but 127.0.0.1 unresolvable, so nothing can come from a CDN, and
loads: the home page (light and dark), the API entry of `AdvantageUpdating`, a notebook page,
a page of equations and the search results for "advantage". It fails on a JavaScript
exception or console error, a request that failed or answered >= 400, an image that did not
load, math left unrendered (an `arithmatex` element without MathJax's output, or raw TeX
delimiters on the page) and an empty search; it writes a screenshot of each page to
SHOTS_DIR (default `site-check`).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import websocket  # websocket-client, in the docs extra

TIMEOUT = 30.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout: float = TIMEOUT) -> bytes:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return bytes(r.read())
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


@contextlib.contextmanager
def process(args: list[str], **kwargs: Any) -> Iterator[subprocess.Popen[bytes]]:
    """Runs ``args`` in a process group of its own, ended with all its children on exit
    (chromium's renderers and helpers outlive a terminated main process otherwise)."""
    proc = subprocess.Popen(
        args,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        **kwargs,
    )
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        # Its children too: wait until the group is gone, at most a few seconds.
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)


class Page:
    """One browser tab, over the DevTools protocol."""

    def __init__(self, ws_url: str) -> None:
        self.ws = websocket.create_connection(ws_url, timeout=TIMEOUT, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict[str, Any]] = []
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=1280,
            height=900,
            deviceScaleFactor=1,
            mobile=False,
        )

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        my_id = self.next_id
        self.ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == my_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return dict(message.get("result", {}))
            if "method" in message:
                self.events.append(message)

    def pump(self, seconds: float) -> None:
        """Collects events for a while (console messages, failed requests)."""
        self.ws.settimeout(0.05)
        deadline = time.monotonic() + seconds
        try:
            while time.monotonic() < deadline:
                try:
                    message = json.loads(self.ws.recv())
                except websocket.WebSocketTimeoutException:
                    continue
                if "method" in message:
                    self.events.append(message)
        finally:
            self.ws.settimeout(TIMEOUT)

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, what: str, timeout: float = TIMEOUT) -> Any:
        deadline = time.monotonic() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}")
            self.pump(0.2)

    def open(self, url: str) -> None:
        self.events.clear()
        self.call("Page.navigate", url=url)
        self.wait_for("document.readyState === 'complete'", f"{url} to load")

    def screenshot(self, path: Path) -> None:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.write_bytes(base64.b64decode(data))

    def problems(self) -> list[str]:
        out = []
        for e in self.events:
            method, p = e["method"], e.get("params", {})
            if method == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                text = d.get("exception", {}).get("description") or d.get("text")
                out.append(f"JavaScript exception: {text}")
            elif method == "Runtime.consoleAPICalled" and p.get("type") == "error":
                args = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
                out.append(f"console error: {args}")
            elif method == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"browser error: {p['entry']['text']} {p['entry'].get('url', '')}")
            elif method == "Network.loadingFailed" and not p.get("canceled"):
                out.append(f"request failed: {p.get('errorText')} (request {p['requestId']})")
            elif method == "Network.responseReceived" and p["response"]["status"] >= 400:
                out.append(f"HTTP {p['response']['status']}: {p['response']['url']}")
        return out


BROKEN_IMAGES = """[...document.images]
  .filter(i => !i.complete || i.naturalWidth === 0)
  .map(i => i.getAttribute('src'))"""

# Math typeset by MathJax: every arithmatex element holds an mjx-container, and no raw TeX
# delimiters are left in the text of the article.
MATH_DONE = """(() => {
  const math = [...document.querySelectorAll('.arithmatex')];
  return math.length > 0 && math.every(m => m.querySelector('mjx-container'));
})()"""
MATH_LEFT = """(() => {
  const text = document.querySelector('article').innerText;
  return ['\\\\(', '\\\\[', '\\\\frac', '\\\\tag'].filter(s => text.includes(s));
})()"""


def check_page(
    page: Page, url: str, shot: Path, *, math: bool, extra: str | None = None, what: str = ""
) -> list[str]:
    page.open(url)
    failures = []
    if math:
        try:
            page.wait_for(MATH_DONE, "MathJax to typeset the page's math")
        except AssertionError as e:
            failures.append(str(e))
        left = page.evaluate(MATH_LEFT)
        if left:
            failures.append(f"unrendered math: {left}")
    if extra:
        try:
            page.wait_for(extra, what)
        except AssertionError as e:
            failures.append(str(e))
    page.evaluate("window.scrollTo(0, 0)")
    page.pump(0.5)
    broken = page.evaluate(BROKEN_IMAGES)
    if broken:
        failures.append(f"images that did not load: {broken}")
    failures += page.problems()
    page.screenshot(shot)
    return [f"{url}: {f}" for f in failures]


def main() -> int:
    site = Path(sys.argv[1] if len(sys.argv) > 1 else "site").resolve()
    shots = Path(sys.argv[2] if len(sys.argv) > 2 else "site-check").resolve()
    shots.mkdir(parents=True, exist_ok=True)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        print("docs check: no chromium on PATH", file=sys.stderr)
        return 2
    http_port, cdp_port = free_port(), free_port()
    base = f"http://127.0.0.1:{http_port}"
    with (
        tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile,
        process(
            [
                sys.executable,
                "-m",
                "http.server",
                str(http_port),
                "--bind",
                "127.0.0.1",
                "--directory",
                str(site),
            ]
        ),
        process(
            [
                browser,
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-dev-shm-usage",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--hide-scrollbars",
                # Nothing but the local server resolves: a CDN fetch fails the check.
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
                f"--remote-debugging-port={cdp_port}",
                "--remote-debugging-address=127.0.0.1",
                f"--user-data-dir={profile}",
                "about:blank",
            ],
            env={**os.environ, "HOME": profile},
        ),
    ):
        wait_http(f"{base}/index.html")
        targets = json.loads(wait_http(f"http://127.0.0.1:{cdp_port}/json/list"))
        ws_url = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
        page = Page(ws_url)
        failures: list[str] = []
        failures += check_page(page, f"{base}/index.html", shots / "home.png", math=True)
        failures += check_page(page, f"{base}/learners/", shots / "learners.png", math=True)
        failures += check_page(
            page,
            f"{base}/residual/",
            shots / "residual.png",
            math=True,
            extra="document.querySelectorAll('mjx-merror').length === 0",
            what="the residual page's TeX without errors",
        )
        failures += check_page(
            page,
            f"{base}/api/learners/#advantage_updating.AdvantageUpdating",
            shots / "api-advantage-updating.png",
            math=False,
            extra="""(() => {
              const h = document.getElementById('advantage_updating.AdvantageUpdating');
              const sig = document.querySelector('.doc-signature');
              return !!(h && sig && sig.innerText.includes('n_systems')
                && document.getElementById('advantage_updating.AdvantageUpdating.learn'));
            })()""",
            what="the AdvantageUpdating entry with its signature and learn()",
        )
        failures += check_page(
            page,
            f"{base}/notebooks/01_reproduce_baird_1994/",
            shots / "notebook.png",
            math=False,
            extra="document.querySelectorAll('.jp-Cell').length > 3",
            what="the notebook's cells",
        )
        failures += check_page(
            page,
            f"{base}/paper/",
            shots / "paper.png",
            math=True,
            extra="[...document.images].filter(i => i.naturalWidth > 0).length >= 4",
            what="the paper page's four figures",
        )
        failures += check_page(
            page,
            f"{base}/index.html?q=advantage",
            shots / "search.png",
            math=False,
            extra="document.querySelectorAll('.md-search-result__item').length > 0",
            what="search results for 'advantage'",
        )
        n_results = page.evaluate("document.querySelectorAll('.md-search-result__item').length")
        # The dark theme, as a reader whose system prefers it gets it on a first visit
        # (Material keeps the palette of earlier visits in localStorage: forget it).
        page.call(
            "Emulation.setEmulatedMedia",
            features=[{"name": "prefers-color-scheme", "value": "dark"}],
        )
        page.open(f"{base}/paper/")
        page.evaluate("localStorage.clear()")
        failures += check_page(page, f"{base}/paper/", shots / "paper-dark.png", math=True)
        scheme = page.evaluate("document.body.getAttribute('data-md-color-scheme')")
        if scheme != "slate":
            failures.append(f"dark theme: color scheme {scheme!r}, not 'slate'")
        page.ws.close()
    for f in failures:
        print(f"docs check: FAIL {f}", file=sys.stderr)
    if failures:
        return 1
    print(
        f"docs check: home, learners, API, notebook, paper (light and dark) and search "
        f"({n_results} results for 'advantage') rendered with no error; screenshots in {shots}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
