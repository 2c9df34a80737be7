"""The README's commands, run as written, in order, in a fresh copy of the repository.

A newcomer reads README.md top to bottom and types its commands in a fresh clone. This test
does the same: it copies the files git tracks (what a clone holds; nothing built, nothing
ignored) into a temporary folder, links the existing ``.venv`` in (``make setup`` made it),
and runs every command of every ``sh``/``bash``/``console`` block (and the ``python``
snippet) in order, each in its own ``bash``, failing on the first that exits non-zero. Every
file a command reads must be in the repository or made by a command before it.

A few commands are not run, each for the reason :data:`SKIPPED` gives, with where else it is
tested; each is still checked cheaply (``make -n TARGET``, or the command with ``--help``
added: the interpreter, the script and its options exist). ``make setup`` is not repeated
either: a ``make`` target runs without its set-up step, on the .venv that set-up made.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

SHELLS = ("sh", "bash", "console", "shell")
"""Fenced block languages whose lines are shell commands."""

SKIPPED = {
    "make run": "the whole demo, ~4 minutes: tests/e2e/test_demo.py runs the same `embryo "
                "demo` on a small recipe",
    "make test": "the test suite, of which this test is a part",
    "make bench": "the benchmarks take minutes by design and are scripts, not timed tests "
                  "(DESIGN.md §5)",
    ".venv/bin/dask scheduler": "a server that runs until stopped, on its own machine: "
                                "tests/stimset/test_build.py builds a set on a Dask "
                                "LocalCluster, tests/cli/test_cli_build.py refuses an "
                                "address where no scheduler listens",
    ".venv/bin/embryo serve": "a server that runs until stopped: tests/online/test_online.py "
                              "runs it and drives whole sessions in Chromium against it",
    ".venv/bin/dask worker": "a server on each worker machine (see dask scheduler)",
    ".venv/bin/embryo select lineage/ --category K --feature size": "grows the pool until 30 "
        "members reach a bimodal size, a minute and a half: tests/cli/test_cli_evolve.py::"
        "test_select_writes_the_extended_lineage_selection_and_figure runs `embryo select` "
        "on a small lineage, tests/phylogenesis/test_distribution.py the bimodal target and "
        "the growing pool",
    ".venv/bin/embryo build stimuli/recipes/bimodal-size.toml": "120 images of the Figure-3 "
        "lineage, minutes: tests/stimset/test_sizes.py builds the same kind of targets on a "
        "small recipe and checks them on the masks",
    ".venv/bin/python scripts/difficulty_sweep.py": "18 to 36 stimulus sets built and "
        "measured, half an hour: tests/stimset parses its recipes, tests/inference/"
        "test_expected_accuracy.py checks the ideal observer it measures with",
    ".venv/bin/embryo build stimuli/recipes/luminance.toml": "80 relit images of the "
        "Figure-3 lineage, minutes: tests/stimset/test_photometry.py builds luminance and "
        "contrast targets on a small recipe and checks every image",
    ".venv/bin/embryo demo --recipe stimuli/recipes/camouflage3.toml": "the main job on "
        "96 camouflaged images and 4 sessions, minutes: tests/inference/test_camouflage.py "
        "runs `embryo demo` on a small camouflaged 3-category recipe",
    ".venv/bin/python analysis/recovery.py": "200 simulated participants analysed one by one, "
        "half a minute: tests/inference/test_recovery.py recovers 30 of them the same way",
    ".venv/bin/python analysis/model_recovery.py": "160 simulated observers on 400 test items, a "
        "minute: tests/inference/test_models.py recovers each kind of observer on "
        "a small set the same way",
    ".venv/bin/python analysis/population.py": "20 simulated populations, a minute: "
        "tests/inference/test_population.py recovers a population the same way",
    ".venv/bin/embryo demo --recipe stimuli/recipes/morph.toml": "the main job on a "
        "morph-continuum set, minutes: tests/e2e/test_morph_study.py runs `embryo demo` on a "
        "small morph recipe",
    ".venv/bin/embryo assign stimuli/sets/demo": "needs the demo's own set (120 images, "
        "`make run` builds it): tests/stimset/test_rotation.py assigns rotating folds under "
        "carry-over balance and a run limit, and checks the same printout",
    ".venv/bin/embryo build stimuli/recipes/demo.toml --out stimuli/sets/demo --scheduler":
        "needs the scheduler above, at a machine's own address",
    ".venv/bin/embryo run --participant P01": "a person at the keyboard: "
        "tests/experiment/test_experiment_session.py runs sessions by real key presses "
        "(xdotool under Xvfb), ended by Escape and finished with --resume",
    ".venv/bin/python experiments/category_learning/run.py": "a person at the keyboard: "
        "test_experiment_session.py::test_without_a_display runs the script itself",
}
"""Commands not run (matched by how they start), and why."""


@dataclass(frozen=True)
class Command:
    """One command of the README: its text, block language and the line it starts on."""

    text: str
    language: str
    line: int

    @property
    def skipped(self) -> str | None:
        return next((why for start, why in SKIPPED.items() if self.text.startswith(start)),
                    None)

    def shell(self) -> str:
        """The command as run: as written, but a ``make`` target without its set-up step.

        ``make lint`` first runs ``make setup`` (scripts/setup.sh), which this test does not
        repeat: the suite runs on the .venv it made, and run from the copy it could reinstall
        the toolkit from a folder about to be deleted.
        """
        if self.text.startswith("make "):
            return f"make -o setup {self.text.removeprefix('make ')}"
        return self.text

    def dry(self) -> str:
        """The cheap check of a skipped command."""
        if self.text.startswith("make "):
            return f"make -n {self.text.split()[1]}"
        return f"{self.text.split('#')[0].strip()} --help"


def readme_commands(text: str) -> list[Command]:
    """Every shell command (continuation lines joined) and every python snippet, in order."""
    found: list[Command] = []
    for match in re.finditer(r"^```(\w*)[^\n]*\n(.*?)^```", text, re.M | re.S):
        language, body = match.group(1), match.group(2)
        first = text.count("\n", 0, match.start()) + 2
        if language == "python":
            found.append(Command(body, "python", first))
        if language not in SHELLS:
            continue
        pending, start = "", first
        for number, line in enumerate(body.splitlines(), first):
            if language == "console":
                line = line.removeprefix("$ ")
            if not pending:
                start = number
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1] + " "
                continue
            command, pending = (pending + line).strip(), ""
            if command and not command.startswith("#"):
                found.append(Command(command, language, start))
    return found


COMMANDS = readme_commands(README.read_text(encoding="utf-8"))


def test_the_readme_is_read_as_expected():
    shell = [c for c in COMMANDS if c.language != "python"]
    assert len(shell) > 30 and sum(c.language == "python" for c in COMMANDS) == 1
    assert any(c.text.startswith(".venv/bin/embryo analyze --data ") and "--out report/" in
               c.text for c in shell), "the continuation line was not joined"
    for start in SKIPPED:  # a stale entry would hide nothing, or the wrong thing
        assert any(c.text.startswith(start) for c in shell), f"no README command: {start}"


def test_every_command_names_the_venvs_interpreter():
    """Either ``.venv/bin/...`` or ``make``: never a bare ``python`` or ``embryo``."""
    for c in COMMANDS:
        if c.language != "python":
            assert c.text.startswith((".venv/bin/", "make ")), f"README line {c.line}: {c.text}"


def test_the_scene_file_shown_is_the_one_shipped():
    blocks = re.findall(r"^```toml\n(.*?)^```", README.read_text(encoding="utf-8"), re.M | re.S)
    assert blocks == [(ROOT / "stimuli" / "scenes" / "example.toml").read_text()]


def fresh_copy(dest: Path) -> Path:
    """The files git tracks here (as they are in the working tree), and the .venv linked."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                            check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        source = ROOT / name
        if source.is_file() or source.is_symlink():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name, follow_symlinks=False)
    (dest / ".venv").symlink_to(ROOT / ".venv")
    # numba's on-disk cache (keyed by each source file's mtime and size, which copy2 keeps):
    # the Python snippet imports the copy's toolkit and would otherwise compile the growth
    # kernels afresh (half a minute) to test nothing more.
    for cached in ROOT.glob("toolkit/**/__pycache__/*.nb[ic]"):
        target = dest / cached.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(cached, target)
    return dest


@pytest.mark.slow
def test_every_readme_command_runs_as_written(tmp_path):
    copy = fresh_copy(tmp_path / "clone")
    env = {k: v for k, v in os.environ.items() if k not in ("EMBRYO_VERBOSITY", "VIRTUAL_ENV")}
    timings = []
    for c in COMMANDS:
        if c.language == "python":
            argv = [str(copy / ".venv" / "bin" / "python"), "-c", c.text]
        else:
            argv = ["bash", "-euo", "pipefail", "-c", c.dry() if c.skipped else c.shell()]
        start = time.monotonic()
        done = subprocess.run(argv, cwd=copy, env=env, capture_output=True, text=True,
                              timeout=600)
        elapsed = time.monotonic() - start
        timings.append(elapsed)
        what = f"[not run; checked: {c.dry()}]" if c.skipped else c.text[:90]
        print(f"{elapsed:6.1f} s  README line {c.line}: {what}", flush=True)  # pytest -s
        assert done.returncode == 0, (
            f"README line {c.line} exited {done.returncode}: {argv[-1]}\n"
            f"stdout: {done.stdout[-2000:]}\nstderr: {done.stderr[-3000:]}")
    print(f"{sum(timings):6.1f} s in all")
