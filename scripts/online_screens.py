"""Pictures of the browser session, as a participant sees it, for the README.

Builds the site of a stimulus set (on a copy, so its slots stay untouched), serves it with
`embryo serve`, opens it in Debian's headless Chromium (Playwright) and answers as a person
would, taking a screenshot of each screen: the instructions (with example images when the
config asks), an image with the key reminder, the feedback, the block break, the test
instructions, the end; then the page's message for a tampered image and for a missing id.
The shots are put side by side, each captioned, in one PNG.

    .venv/bin/python scripts/online_screens.py --stimuli /tmp/demo-set \
        --out docs/images/online-screens.png
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ("instructions", "trial", "feedback", "block_break", "test", "end", "tampered",
         "no id")


def serve(site: Path, data: Path) -> tuple[subprocess.Popen[str], str]:
    process = subprocess.Popen([sys.executable, "-m", "toolkit.cli.main", "serve", str(site),
                                "--data", str(data), "--port", "0"], cwd=ROOT,
                               stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    line = process.stdout.readline()
    found = re.search(r"http://\S+?/", line)
    if not found:
        process.kill()
        raise SystemExit(f"embryo serve said {line!r}")
    return process, found.group(0)


def session(page, folder: Path) -> None:  # type: ignore[no-untyped-def]
    """Answer the whole session, taking each screen once."""
    taken: set[str] = set()
    deadline = time.monotonic() + 600
    pressed: dict[tuple[str, int], float] = {}
    while time.monotonic() < deadline:
        state = page.evaluate("window.embryoState || {}") or {}
        if state.get("stopped"):
            raise SystemExit(f"the page stopped: {state['stopped']}")
        if state.get("done"):
            page.screenshot(path=str(folder / "end.png"))
            return
        screen, during = state.get("screen"), state.get("during")
        index = int(state.get("index") or 0)
        if screen and screen != "end":
            if screen not in taken:
                time.sleep(0.3)
                page.screenshot(path=str(folder / f"{screen}.png"))
                taken.add(screen)
            last = pressed.get((screen, index))
            if last is None or time.monotonic() - last > 0.5:
                pressed[(screen, index)] = time.monotonic()
                page.keyboard.press("Space")
        elif during == "image" and ("trial", index) not in pressed:
            if "trial" not in taken:
                page.screenshot(path=str(folder / "trial.png"))
                taken.add("trial")
            pressed[("trial", index)] = time.monotonic()
            stimulus = str(state.get("stimulus", ""))
            keys = state["keys"]
            page.keyboard.press(keys.get(stimulus.split("-")[0], next(iter(keys.values()))))
        elif during == "feedback" and "feedback" not in taken:
            page.screenshot(path=str(folder / "feedback.png"))
            taken.add("feedback")
        time.sleep(0.01)
    raise SystemExit("the session did not end in 10 minutes")


def message(page, url: str, path: Path) -> None:  # type: ignore[no-untyped-def]
    page.goto(url)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if (page.evaluate("window.embryoState || {}") or {}).get("stopped"):
            page.screenshot(path=str(path))
            return
        time.sleep(0.05)
    raise SystemExit(f"{url}: no message")


def sheet(folder: Path, out: Path, width: int = 480) -> None:
    tiles = []
    for name in SHOTS:
        with Image.open(folder / f"{name.replace(' ', '_')}.png") as img:
            shot = img.convert("RGB")
        shot = shot.resize((width, round(shot.height * width / shot.width)))
        tile = Image.new("RGB", (shot.width, shot.height + 28), "white")
        tile.paste(shot, (0, 28))
        ImageDraw.Draw(tile).text((8, 7), name.replace("_", " "), fill="black")
        tiles.append(tile)
    columns = 4
    rows = (len(tiles) + columns - 1) // columns
    w, h = tiles[0].size
    canvas = Image.new("RGB", (columns * w + (columns + 1) * 8, rows * h + (rows + 1) * 8),
                       "white")
    for i, tile in enumerate(tiles):
        canvas.paste(tile, (8 + (i % columns) * (w + 8), 8 + (i // columns) * (h + 8)))
    out.parent.mkdir(parents=True, exist_ok=True)
    canvas.save(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stimuli", type=Path, required=True)
    parser.add_argument("--config", type=Path,
                        default=ROOT / "experiments" / "category_learning" / "config.toml")
    parser.add_argument("--examples", action="store_true",
                        help="show one example of each category on the instructions")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" /
                        "online-screens.png")
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    from toolkit.online.site import build_site

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        stimuli = work / "set"
        shutil.copytree(args.stimuli, stimuli, ignore=shutil.ignore_patterns("assignments"))
        config = args.config
        if args.examples:
            text = config.read_text(encoding="utf-8")
            text = re.sub(r"(?m)^examples = false", "examples = true", text)
            config = work / "config.toml"
            config.write_text(text, encoding="utf-8")
        site = build_site(stimuli, work / "site", config=config)
        process, url = serve(site, work / "data")
        shots = work / "shots"
        shots.mkdir()
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=shutil.which("chromium"),
                                            args=["--no-sandbox"])
                page = browser.new_page(viewport={"width": 960, "height": 720})
                page.goto(url + "?PROLIFIC_PID=demo01")
                session(page, shots)
                message(page, url, shots / "no_id.png")
                image = next((site / "stimuli" / "images").glob("*.png"))
                image.write_bytes(image.read_bytes()[:-8])
                message(page, url + "?participant=demo02", shots / "tampered.png")
                browser.close()
        finally:
            process.terminate()
            process.wait()
        sheet(shots, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
