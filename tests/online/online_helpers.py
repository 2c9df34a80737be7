"""Helpers of the online tests: a study server in its own process, and Debian's Chromium
driven by Playwright with real key events (nothing is downloaded: the system browser).

The page says where it stands in ``window.embryoState`` (its mode, the trial index, what is
on screen); :class:`Participant` reads it and presses keys as a person would: space on each
screen, and on each trial's image the key its ``choose`` gives (``""``: no answer).
"""

from __future__ import annotations

import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


class Server:
    """``embryo serve SITE --data DATA`` in a child process (``port`` 0: any free one)."""

    def __init__(self, site: Path, data: Path, port: int = 0) -> None:
        self.site, self.data = site, data
        self.stderr = data.parent / f"serve-{data.name}.stderr"
        with open(self.stderr, "ab") as err:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "toolkit.cli.main", "serve", str(site), "--data",
                 str(data), "--port", str(port)],
                cwd=REPO, stdout=subprocess.PIPE, stderr=err, text=True)
        lines: queue.Queue[str] = queue.Queue()
        self.reader = threading.Thread(target=self._read, args=(lines,), daemon=True)
        self.reader.start()
        try:
            line = lines.get(timeout=60)
        except queue.Empty:
            line = ""
        found = re.search(r"http://[\d.]+:(\d+)/", line)
        if not found:
            self.stop()
            raise AssertionError(f"embryo serve said {line!r}; stderr: "
                                 f"{self.stderr.read_text()[-2000:]}")
        self.url, self.port = found.group(0), int(found.group(1))

    def _read(self, lines: queue.Queue[str]) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            lines.put(line)

    def kill(self) -> None:
        """SIGKILL: no handler runs, nothing is flushed that was not already."""
        self.process.send_signal(signal.SIGKILL)
        self.stop()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self.process.wait()
        self.reader.join(timeout=10)
        if self.process.stdout is not None:
            self.process.stdout.close()


@contextmanager
def server(site: Path, data: Path) -> Iterator[Server]:
    running = Server(site, data)
    try:
        yield running
    finally:
        running.stop()


@contextmanager
def static_host(folder: Path) -> Iterator[str]:
    """Any plain web server (a lab's web space): ``folder`` over HTTP, no study server."""
    import functools
    import http.server

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args: Any) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(Quiet, directory=str(folder)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/"
    finally:
        httpd.shutdown()
        httpd.server_close()


@contextmanager
def chromium() -> Iterator[Any]:
    """Debian's headless Chromium under Playwright."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM,
                                    args=["--no-sandbox", "--disable-gpu"])
        try:
            yield browser
        finally:
            browser.close()


class Participant:
    """One page, answered as a person would (see the module docstring)."""

    def __init__(self, browser: Any, url: str, choose: Callable[[int], str] | None = None,
                 shots: Path | None = None, init_script: str | None = None) -> None:
        self.context = browser.new_context(viewport={"width": 800, "height": 600})
        if init_script:
            self.context.add_init_script(init_script)
        self.page = self.context.new_page()
        self.choose = choose or (lambda index: "f")
        self.shots = shots
        self.answered: set[int] = set()
        self.pressed: dict[tuple[str, int], float] = {}
        self.state: dict[str, Any] = {}
        self.page.goto(url)

    def step(self) -> dict[str, Any]:
        """Look at the page once and press what a person would now; returns its state."""
        state = self.page.evaluate("window.embryoState || {}") or {}
        self.state = state
        if state.get("stopped") or state.get("done"):
            return state
        screen, index = state.get("screen"), int(state.get("index") or 0)
        if screen and screen != "end":
            last = self.pressed.get((screen, index))
            if last is None or time.monotonic() - last > 0.5:  # not yet listening: again
                if last is None and self.shots is not None:
                    self.page.screenshot(path=str(self.shots / f"{screen}.png"))
                self.pressed[(screen, index)] = time.monotonic()
                self.page.keyboard.press("Space")
        elif state.get("during") == "image" and index not in self.answered:
            self.answered.add(index)
            if self.shots is not None and index == 0:
                self.page.screenshot(path=str(self.shots / "trial.png"))
            key = self.choose(index)
            if key:
                self.page.keyboard.press(key)
        elif (self.shots is not None and state.get("during") == "feedback"
              and not (self.shots / "feedback.png").exists()):
            self.page.screenshot(path=str(self.shots / "feedback.png"))
        return state

    def run(self, until: Callable[[dict[str, Any]], bool] | None = None,
            timeout: float = 90.0) -> dict[str, Any]:
        """Step until the page is done or stopped (or ``until`` its state)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.step()
            if state.get("stopped") or state.get("done") or (until and until(state)):
                return state
            time.sleep(0.01)
        raise AssertionError(f"the page did not finish in {timeout} s: {self.state}; it "
                             f"shows {self.page.inner_text('body')[:300]!r}")

    def message(self) -> str:
        return str(self.page.inner_text("#embryo-status"))

    def close(self) -> None:
        self.context.close()


def run_all(participants: Sequence[Participant], timeout: float = 180.0) -> None:
    """Drive several pages at once, round robin, until every one is done."""
    deadline = time.monotonic() + timeout
    pending = list(participants)
    while pending and time.monotonic() < deadline:
        for p in list(pending):
            state = p.step()
            if state.get("stopped"):
                raise AssertionError(f"a page stopped: {state['stopped']}")
            if state.get("done"):
                pending.remove(p)
        time.sleep(0.005)
    if pending:
        raise AssertionError(f"{len(pending)} pages did not finish in {timeout} s")
