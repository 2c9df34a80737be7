import errno
import os

import pytest

from toolkit.errors import InputError
from toolkit.io import atomic, is_part, remove_parts, staged, write_text


def test_atomic_write_fsyncs_the_file_and_its_folder_before_and_after_the_rename(
        tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append(os.path.realpath(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    write_text(tmp_path / "a.json", "{}\n")
    assert synced[0].endswith(".part")  # the bytes, before the rename
    assert synced[1] == str(tmp_path.resolve())  # the rename itself
    assert (tmp_path / "a.json").read_text() == "{}\n"
    assert list(tmp_path.iterdir()) == [tmp_path / "a.json"]


def test_a_full_disk_is_reported_naming_the_file_and_leaves_nothing(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic, "fsync_file", lambda path: full(0))
    with pytest.raises(OSError) as caught:
        write_text(tmp_path / "manifest.json", "{}\n")
    assert caught.value.errno == errno.ENOSPC
    assert caught.value.filename == str(tmp_path / "manifest.json")
    assert "No space left" in caught.value.strerror
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_in_the_cli_names_the_file(cli, tmp_path, monkeypatch):
    from toolkit.io import write_mesh
    from toolkit.mesh import icosahedron

    mesh = write_mesh(icosahedron(), tmp_path / "a.obj")
    monkeypatch.setattr(atomic, "fsync_file", lambda path: (_ for _ in ()).throw(
        OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))))
    status, _, err = cli("print", str(mesh), "--out", str(tmp_path / "p"))
    assert status == 2 and "No space left on device" in err and "a.stl" in err
    assert len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.obj"]


def test_unfinished_writes_are_recognised_and_removed(tmp_path):
    (tmp_path / "sub").mkdir()
    stale = tmp_path / "sub" / ".G0-0.obj.123.part"
    stale.write_text("half")
    (tmp_path / "G0-0.obj").write_text("whole")
    assert is_part(stale) and not is_part(tmp_path / "G0-0.obj")
    assert remove_parts(tmp_path) == [stale]
    assert not stale.exists() and (tmp_path / "G0-0.obj").exists()


def test_a_staged_folder_appears_only_when_the_block_succeeds(tmp_path):
    out = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError), staged(out) as stage:
        write_text(stage / "a.txt", "a")
        raise RuntimeError("refused half-way")
    assert list(tmp_path.iterdir()) == []
    with staged(out) as stage:
        (stage / "sub").mkdir()
        write_text(stage / "sub" / "b.txt", "b")
    assert (out / "sub" / "b.txt").read_text() == "b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new"]


def test_a_staged_output_never_replaces_an_input_or_its_sidecar(tmp_path):
    (tmp_path / "e.obj").write_text("mesh")
    (tmp_path / "e.json").write_text("genotype")
    for name in ("e.obj", "e.json"):
        with pytest.raises(InputError, match=f"would overwrite the input .*{name}"), \
                staged(tmp_path, inputs=[tmp_path / "e.obj"]) as stage:
            write_text(stage / name, "output")
        assert (tmp_path / "e.obj").read_text() == "mesh"
        assert (tmp_path / "e.json").read_text() == "genotype"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.json", "e.obj"]


def test_an_output_folder_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is a file; expected a folder"), \
            staged(tmp_path / "f" / "sub"):
        pass
