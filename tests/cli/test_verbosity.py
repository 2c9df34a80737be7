"""``embryo -q`` and ``embryo -v`` through the real command: what each prints, and where."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
from pathlib import Path

from toolkit.progress import ENV

GROW = ["grow", "--seed", "3", "--cycles", "4"]


def embryo(*args: str, cwd: Path, env: dict[str, str] | None = None
           ) -> subprocess.CompletedProcess[str]:
    environment = {k: v for k, v in os.environ.items() if k != ENV} | (env or {})
    return subprocess.run([sys.executable, "-m", "toolkit.cli.main", *args], cwd=cwd,
                          env=environment, capture_output=True, text=True, timeout=300)


def on_a_terminal(*args: str, cwd: Path) -> str:
    """What ``embryo ARGS`` writes to stderr when stderr is a terminal (stdout a pipe)."""
    leader, follower = pty.openpty()
    env = {k: v for k, v in os.environ.items() if k != ENV}
    with subprocess.Popen([sys.executable, "-m", "toolkit.cli.main", *args], cwd=cwd,
                          env=env, stdout=subprocess.DEVNULL, stderr=follower) as proc:
        os.close(follower)
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the terminal's other end closed
                break
            if not chunk:
                break
            chunks.append(chunk)
        assert proc.wait(timeout=300) == 0
    os.close(leader)
    return b"".join(chunks).decode()


def test_default_quiet_and_verbose_output(tmp_path):
    normal = embryo(*GROW, "--out", "a.obj", cwd=tmp_path)
    assert normal.returncode == 0, normal.stderr
    assert normal.stdout.startswith("a.obj: ") and normal.stdout.count("\n") == 1
    assert normal.stderr == ""

    quiet = embryo("-q", *GROW, "--out", "b.obj", cwd=tmp_path)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout == "" and quiet.stderr == ""
    assert (tmp_path / "b.obj").read_bytes() == (tmp_path / "a.obj").read_bytes()

    verbose = embryo("--verbose", *GROW, "--out", "c.obj", cwd=tmp_path)
    assert verbose.returncode == 0, verbose.stderr
    assert verbose.stdout.startswith("c.obj: ")
    lines = verbose.stderr.splitlines()
    assert lines[0].startswith("embryo grow: embryo-toolkit ") and "Python 3." in lines[0]
    assert lines[-1].startswith("embryo grow: exit status 0 after ") and lines[-1].endswith(" s")


def test_quiet_still_reports_errors_and_problems(tmp_path):
    bad = embryo("-q", "grow", "--cycles", "9999", "--out", "e.obj", cwd=tmp_path)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.splitlines() == ["embryo grow: error: --cycles 9999 is out of range; "
                                       "expected 0..400"]
    assert not (tmp_path / "e.obj").exists()

    good = embryo("-q", *GROW, "--out", "good.obj", cwd=tmp_path)
    assert good.returncode == 0
    lines = (tmp_path / "good.obj").read_text().splitlines()
    faces = [line for line in lines if line.startswith("f ")]
    flipped = [line for line in lines if not line.startswith("f ")] + [
        "f " + " ".join(reversed(f.split()[1:])) for f in faces[:1]] + faces[1:]
    (tmp_path / "bad.obj").write_text("\n".join(flipped) + "\n")
    check = embryo("-q", "check", "good.obj", "bad.obj", cwd=tmp_path)
    assert check.returncode == 1
    assert check.stdout.startswith("bad.obj: ") and check.stdout.count("\n") == 1  # not good


def test_progress_bar_on_a_terminal_unless_quiet_and_a_line_when_verbose(tmp_path):
    batch = [*GROW, "--count", "2", "--jobs", "1"]
    bar = on_a_terminal(*batch, "--out", "normal", cwd=tmp_path)
    assert "growing [" in bar and "2/2" in bar
    assert on_a_terminal("-q", *batch, "--out", "quiet", cwd=tmp_path) == ""
    verbose = embryo("-v", *batch, "--out", "verbose", cwd=tmp_path)  # stderr not a terminal
    assert verbose.returncode == 0, verbose.stderr
    assert "growing [" not in verbose.stderr
    assert any(line.startswith("growing: 2 of 2 in ") for line in verbose.stderr.splitlines())


def test_the_level_passes_to_child_processes_and_is_restored(tmp_path, cli, monkeypatch):
    inherited = embryo(*GROW, "--out", "e.obj", cwd=tmp_path, env={ENV: "-1"})
    assert inherited.returncode == 0 and inherited.stdout == ""
    monkeypatch.delenv(ENV, raising=False)
    status, out, err = cli("-q", *GROW, "--out", str(tmp_path / "f.obj"))
    assert (status, out, err) == (0, "", "")
    assert ENV not in os.environ  # main() leaves the environment as it found it
    status, out, _ = cli(*GROW, "--out", str(tmp_path / "g.obj"))
    assert status == 0 and out.startswith(f"{tmp_path / 'g.obj'}: ")
