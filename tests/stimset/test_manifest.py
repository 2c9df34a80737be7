"""The manifest protects itself: a content digest recorded in it, and its sha256 beside it."""

from __future__ import annotations

import json

import pytest
from test_counterbalance import make_set

from toolkit.stimset.manifest import DIGEST, MANIFEST, load_set, verify


def swap_a_label(root) -> None:
    """Edit manifest.json the way a careless hand would: still valid JSON, K became L."""
    path = root / MANIFEST
    record = json.loads(path.read_text(encoding="utf-8"))
    first = next(s for s in record["stimuli"] if s["category"] == "K")
    first["category"] = "L"
    path.write_text(json.dumps(record, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def test_a_fresh_manifest_records_its_digest_and_verifies(tmp_path):
    stimset = make_set(tmp_path / "set")
    assert stimset.digest == stimset.content_sha256 and verify(stimset) == []
    assert (stimset.root / DIGEST).read_text() == f"{stimset.sha256}  {MANIFEST}\n"


def test_a_label_swapped_in_the_manifest_fails_verify_naming_the_manifest(tmp_path, cli):
    root = make_set(tmp_path / "set").root
    swap_a_label(root)
    status, _, err = cli("verify", str(root))
    assert status == 1 and f"changed: {MANIFEST}" in err and "edited" in err


@pytest.mark.parametrize("edit", ["content", "content and its digest", "digest file"])
def test_every_kind_of_manifest_edit_is_caught(tmp_path, edit):
    root = make_set(tmp_path / "set").root
    if edit == "digest file":
        (root / DIGEST).write_text("0" * 64 + f"  {MANIFEST}\n")
    else:
        swap_a_label(root)
        if edit == "content and its digest":  # a careful forger: the beside file still knows
            record = json.loads((root / MANIFEST).read_text())
            from toolkit.stimset.manifest import content_digest

            record["digest"] = content_digest(record)
            (root / MANIFEST).write_text(json.dumps(record, indent=1) + "\n")
    problems = verify(load_set(root))
    assert problems and all(MANIFEST in p for p in problems)


def test_run_analyze_and_assign_refuse_a_label_swapped_set(tmp_path, cli):
    root = make_set(tmp_path / "set").root
    swap_a_label(root)
    commands = [
        ("assign", str(root), "--participants", "2"),
        ("run", "--participant", "P01", "--stimuli", str(root), "--data",
         str(tmp_path / "data"), "--simulate", "random"),
        ("analyze", "--data", str(tmp_path / "data"), "--stimuli", str(root), "--fragments",
         str(tmp_path / "fragments"), "--out", str(tmp_path / "report")),
        ("fragments", "select", str(root), "--out", str(tmp_path / "fragments")),
    ]
    for command in commands:
        status, _, err = cli(*command)
        assert status == 2 and "does not match its manifest" in err and MANIFEST in err, err
        assert len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]
    assert not (root / "assignments").exists()
