"""Helpers of the experiment tests: a small real stimulus set, fast configs, real sessions.

Imported by the tests of this folder (not a conftest: ``conftest`` is the top-level one, and a
second conftest.py here would replace it in ``sys.modules`` for the folders collected later).

The stimulus set is rendered for real (moderngl on llvmpipe): two categories of random blobs,
K on the left of the picture and L on the right, four training and two test exemplars each,
128 x 128 pixels, written with :func:`toolkit.stimset.manifest.write_manifest`.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
SIZE = 128
CATEGORIES = ("K", "L")
TRAIN, TEST = 4, 2
BACKGROUND = (40, 60, 90)

FAST: dict[str, dict[str, Any]] = {
    "experiment": {"data_file": "{participant}_session{session}"},
    "window": {"size": [800, 600]},
    "stimulus": {"size": 0.0, "duration_s": 1.0, "response_s": 1.0, "fixation_s": 0.05},
    "feedback": {"duration_s": 0.1},
    "text": {"end_s": 0.2},
    "simulate": {"rt_s": 0.05, "rt_sd": 0.2},
}
"""Settings that keep a 12-trial session to a few seconds (and its files named as the tests
expect them before the session starts)."""

_template: dict[str, Path] = {}


def _render_set(folder: Path) -> None:
    from toolkit.io import write_mesh
    from toolkit.rendering.renderer import blob, render
    from toolkit.rendering.scene import Scene
    from toolkit.stimset.manifest import Exemplar, Stimulus, write_manifest

    for sub in ("meshes", "images", "masks"):
        (folder / sub).mkdir(parents=True)
    rng = np.random.default_rng(2024)
    exemplars, stimuli = [], []
    for c, x in zip(CATEGORIES, (-0.45, 0.45), strict=True):
        for i in range(TRAIN + TEST):
            eid, role = f"{c}-{i:02d}", "train" if i < TRAIN else "test"
            mesh = blob(rng)
            write_mesh(mesh, folder / f"meshes/{eid}.obj")
            exemplars.append(Exemplar(eid, c, role, f"meshes/{eid}.obj"))
            scene = Scene.from_dict({
                "width": SIZE, "height": SIZE, "samples": 4, "position": [x, 0.1 * i - 0.2],
                "size": {"fill": 0.4}, "view": {"azimuth": 25.0 * i},
                "background": {"color": list(BACKGROUND)}})
            sid = f"{eid}-v0"
            render(mesh, scene).save(folder / f"images/{sid}.png", folder / f"masks/{sid}.png")
            stimuli.append(Stimulus(sid, eid, c, role, f"images/{sid}.png",
                                    f"masks/{sid}.png", scene=scene.to_dict()))
    write_manifest(folder, "blobs", 2024, {}, list(CATEGORIES), exemplars, stimuli)


def stimulus_set(tmp_path_factory: Any, dest: Path) -> Path:
    """A fresh copy of the test set in ``dest`` (rendered once per test run)."""
    if "set" not in _template:
        root = tmp_path_factory.mktemp("template") / "blobs"
        _render_set(root)
        _template["set"] = root
    shutil.copytree(_template["set"], dest)
    return dest


def add_fragments(stimset_root: Path) -> Path:
    """``fragments/``: a 32-pixel crop of one training image of each category, and one
    crop of no category."""
    from PIL import Image

    folder = stimset_root / "fragments"
    for c in CATEGORIES:
        (folder / c).mkdir(parents=True)
        with Image.open(stimset_root / f"images/{c}-00-v0.png") as img:
            img.crop((40, 40, 72, 72)).save(folder / c / "f1.png")
    with Image.open(stimset_root / "images/K-01-v0.png") as img:
        img.crop((0, 0, 32, 32)).save(folder / "corner.png")
    return folder


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(value)


def write_config(path: Path, **sections: Mapping[str, Any]) -> Path:
    """A config.toml of :data:`FAST` with ``sections`` merged in."""
    merged: dict[str, dict[str, Any]] = {k: dict(v) for k, v in FAST.items()}
    for name, values in sections.items():
        merged.setdefault(name, {}).update(values)
    lines = []
    for name, values in merged.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def embryo_run(*args: str) -> list[str]:
    """The command line of ``embryo run ARGS`` in a fresh interpreter."""
    return [sys.executable, "-m", "toolkit.cli.main", "run", *args]


def start(command: list[str], folder: Path, env: Mapping[str, str] | None = None
          ) -> subprocess.Popen[bytes]:
    """Start a session process; its output goes to ``folder/stdout`` and ``folder/stderr``."""
    folder.mkdir(parents=True, exist_ok=True)
    out = open(folder / "stdout", "wb")  # noqa: SIM115 - the child holds it
    err = open(folder / "stderr", "wb")  # noqa: SIM115
    try:
        return subprocess.Popen(command, cwd=REPO, stdout=out, stderr=err,
                                env=dict(env) if env is not None else None)
    finally:
        out.close()
        err.close()


def finish(process: subprocess.Popen[bytes], folder: Path, timeout: float = 90.0
           ) -> tuple[int, str, str]:
    """Wait for a session process; returns (status, stdout, stderr)."""
    try:
        status = process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        raise AssertionError(f"session did not end in {timeout} s; stderr: "
                             f"{(folder / 'stderr').read_text()[-2000:]}") from None
    return (status, (folder / "stdout").read_text(), (folder / "stderr").read_text())


def run(command: list[str], folder: Path, env: Mapping[str, str] | None = None,
        timeout: float = 90.0) -> tuple[int, str, str]:
    return finish(start(command, folder, env), folder, timeout)


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def sidecar(path: Path) -> dict[str, Any]:
    return json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))


def wait_for(condition: Callable[[], Any], timeout: float, what: str,
             process: subprocess.Popen[bytes] | None = None) -> Any:
    """Poll ``condition`` until it is truthy; fail after ``timeout`` or if ``process`` ends."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if process is not None and process.poll() is not None:
            raise AssertionError(f"session ended (status {process.returncode}) while waiting "
                                 f"for {what}")
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def follow(path: Path, process: subprocess.Popen[bytes], timeout: float = 60.0
           ) -> Iterator[str]:
    """The lines of a growing log file as they are written, until ``process`` ends."""
    deadline = time.monotonic() + timeout
    wait_for(path.exists, timeout, f"{path}", process)
    with open(path, encoding="utf-8") as fh:
        pending = ""
        while time.monotonic() < deadline:
            chunk = fh.readline()
            if chunk:
                pending += chunk
                if pending.endswith("\n"):
                    yield pending.rstrip("\n")
                    pending = ""
                continue
            if process.poll() is not None:
                return
            time.sleep(0.005)
    raise AssertionError(f"{path}: session still running after {timeout} s")


def fields(line: str) -> dict[str, str]:
    """The ``key=value`` details of a log line."""
    return dict(part.split("=", 1) for part in line.split()[2:] if "=" in part)


def xdotool_key(name: str) -> None:
    subprocess.run(["xdotool", "key", name], check=True, timeout=10)


def environment(**changes: str | None) -> dict[str, str]:
    """This process's environment with ``changes`` (``None`` removes a variable)."""
    env = dict(os.environ)
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env
