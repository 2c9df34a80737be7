"""Open an HTML report in headless Chromium and check that it loads and shows every figure.

Usage: ``.venv/bin/python scripts/check_report.py REPORT/index.html``

Chromium loads a copy of the page in a 1280 x 1024 window with a small script added that,
once the page has loaded, lists each image's decoded width, any script error and the page's
width. Exit 0 when every figure decoded (width > 0), nothing failed and nothing runs off the
side of the window; 1 naming each problem; 2 when the page or Chromium is missing.
"""

from __future__ import annotations

import html
import re
import shutil
import subprocess
import sys
from pathlib import Path

PROBE = """<script>
window.__errors = [];
window.addEventListener("error", e => window.__errors.push(e.message ? String(e.message)
  : "failed to load " + ((e.target && (e.target.src || e.target.href)) || "a resource")), true);
window.addEventListener("load", () => {
  const images = [...document.images].map(i => i.getAttribute("src") + "=" + i.naturalWidth);
  const probe = document.createElement("pre");
  probe.id = "report-probe";
  const page = document.documentElement;
  probe.textContent = JSON.stringify({images: images, errors: window.__errors,
                                      width: page.scrollWidth, window: page.clientWidth});
  document.body.appendChild(probe);
});
</script>"""


WINDOW = (1280, 1024)
"""The browser window the page is laid out in (a common laptop screen)."""


def chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def check(page: Path) -> tuple[list[str], list[str], int]:
    """(problems, figures seen, figures referenced) for ``page`` opened in Chromium."""
    import json

    browser = chromium()
    if browser is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium)")
    text = page.read_text(encoding="utf-8")
    referenced = re.findall(r'<img[^>]*src="([^"]+)"', text)
    probe_page = page.with_name(f".probe-{page.name}")
    probe_page.write_text(text.replace("</body>", PROBE + "</body>"), encoding="utf-8")
    try:
        done = subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             f"--window-size={WINDOW[0]},{WINDOW[1]}", "--virtual-time-budget=10000",
             "--dump-dom", probe_page.resolve().as_uri()],
            capture_output=True, text=True, timeout=120)
    finally:
        probe_page.unlink(missing_ok=True)
    found = re.search(r'<pre id="report-probe">(.*?)</pre>', done.stdout, re.S)
    if found is None:
        return [f"the page did not finish loading in Chromium (exit {done.returncode})"], [], \
            len(referenced)
    result = json.loads(html.unescape(found.group(1)))
    problems = [f"script error: {e}" for e in result["errors"]]
    if result["width"] > result["window"]:
        problems.append(f"the page is {result['width']} px wide in a {result['window']} px "
                        "window: a table or figure runs off it")
    seen = []
    for entry in result["images"]:
        src, _, width = entry.rpartition("=")
        if int(width) > 0:
            seen.append(src)
        else:
            problems.append(f"figure did not load: {src}")
    return problems, seen, len(referenced)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    page = Path(argv[0])
    if not page.is_file():
        print(f"check_report: report not found: {page}", file=sys.stderr)
        return 2
    try:
        problems, seen, referenced = check(page)
    except FileNotFoundError as exc:
        print(f"check_report: {exc}", file=sys.stderr)
        return 2
    for line in problems:
        print(f"check_report: {page}: {line}", file=sys.stderr)
    if problems or len(seen) != referenced:
        return 1
    print(f"{page}: loads in Chromium; all {len(seen)} figures shown")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
