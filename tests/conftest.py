"""Shared test helpers: running the real ``embryo`` command, and reference mesh checks."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from toolkit.mesh import Mesh

_SCREEN = pytest.StashKey[subprocess.Popen]()
"""The test process's own X screen (Xvfb)."""


SLOW_FIRST = ("tests/test_readme.py", "tests/morphogenesis/test_soundness.py",
              "tests/phylogenesis/test_lineage.py", "tests/e2e/")
"""Modules of minutes, run first: with two test processes, none is then left running alone
at the end (test_readme.py, collected last, was six minutes on its own)."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        return next((i for i, start in enumerate(SLOW_FIRST) if item.nodeid.startswith(start)),
                    len(SLOW_FIRST))

    items.sort(key=rank)  # stable: the rest keep their order


def pytest_configure(config: pytest.Config) -> None:
    """In each of several test processes (pytest-xdist), a virtual X screen and a home of
    its own: the sessions' simulated key presses go to the focused window of their screen,
    and PsychoPy writes its preferences under the home."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if not worker or not os.environ.get("DISPLAY") or shutil.which("Xvfb") is None:
        return
    home = Path(os.environ.get("HOME", "/tmp")) / f"embryo-{worker}"
    home.mkdir(parents=True, exist_ok=True)
    os.environ["HOME"] = str(home)
    read, write = os.pipe()
    screen = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24",
                               "-nolisten", "tcp"], pass_fds=(write,),
                              stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as told:
        number = told.readline().strip()  # Xvfb writes its display number once it listens
    if not number:
        screen.kill()
        raise pytest.UsageError(f"Xvfb for test process {worker} did not start")
    os.environ["DISPLAY"] = f":{number}"
    config.stash[_SCREEN] = screen


def pytest_unconfigure(config: pytest.Config) -> None:
    screen = config.stash.get(_SCREEN, None)
    if screen is not None:
        screen.terminate()
        screen.wait(timeout=30)


def run_embryo(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``embryo ARGS`` in a fresh interpreter, as a user would."""
    return subprocess.run([sys.executable, "-m", "toolkit.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def crossing_pair() -> Mesh:
    """Two icosahedra that pass through each other: closed and outward, but not a sound solid."""
    from toolkit.mesh import icosahedron

    ico = icosahedron()
    return Mesh(np.vstack([ico.vertices, ico.vertices + np.array([0.5, 0.2, 0.1])]),
                np.vstack([ico.faces, ico.faces + len(ico.vertices)]))


def pymeshlab_self_intersecting_faces(mesh: Mesh) -> int:
    """Faces that MeshLab finds intersecting others: the independent reference check."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.array(mesh.vertices),
                               face_matrix=np.array(mesh.faces, dtype=np.int32)))
    ms.compute_selection_by_self_intersections_per_face()
    return int(ms.current_mesh().selected_face_number())


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]):
    """Run ``embryo`` in this process; returns (status, stdout, stderr)."""
    from toolkit.cli.main import main

    def call(*args: str) -> tuple[int, str, str]:
        try:
            status = main(list(args))
        except SystemExit as exc:  # argparse usage errors, --help, --version
            status = int(exc.code or 0)
        out = capsys.readouterr()
        return status, out.out, out.err

    return call
