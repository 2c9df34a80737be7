"""``embryo build --scheduler``: an address where no scheduler listens fails at once."""

from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RECIPE = ROOT / "stimuli" / "recipes" / "demo.toml"


def closed_port() -> int:
    """A port on 127.0.0.1 that nothing listens at (bound, then let go)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def tree(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


def test_an_unreachable_scheduler_fails_fast_with_one_line(cli, tmp_path):
    pytest.importorskip("distributed")  # imported here, so that its import is not timed
    address = f"tcp://127.0.0.1:{closed_port()}"
    start = time.monotonic()
    status, out, err = cli("build", str(RECIPE), "--out", str(tmp_path / "set"),
                           "--scheduler", address)
    elapsed = time.monotonic() - start
    assert status == 2 and out == "", err
    assert err.splitlines() == [f"embryo build: error: cannot reach the Dask scheduler at "
                                f"'{address}' (Connection refused); expected a running "
                                "scheduler, e.g. tcp://host:8786"]
    assert elapsed < 5, f"took {elapsed:.1f} s to refuse"
    assert tree(tmp_path) == []


@pytest.mark.parametrize(("address", "says"), [
    ("tcp://no-such-host.invalid:8786", "unknown host 'no-such-host.invalid'"),
    ("tcp://:8786", "is not a scheduler address"),
    ("tcp://127.0.0.1:99999", "is not a scheduler address"),
])
def test_a_malformed_or_unknown_address_is_one_line(cli, tmp_path, address, says):
    pytest.importorskip("distributed")
    status, _, err = cli("build", str(RECIPE), "--out", str(tmp_path / "set"),
                         "--scheduler", address)
    assert status == 2 and len(err.splitlines()) == 1 and says in err, err
    assert tree(tmp_path) == []


def test_without_dask_the_message_says_how_to_get_it(cli, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    status, _, err = cli("build", str(RECIPE), "--out", str(tmp_path / "set"),
                         "--scheduler", "tcp://127.0.0.1:8786")
    assert status == 2
    assert err.splitlines() == ["embryo build: error: --scheduler needs Dask: pip install "
                                "'embryo-toolkit[cluster]'"]
    assert tree(tmp_path) == []
