"""Selection files: PNGs + JSON round trip, hash checks, clear errors; the fragments figure."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.inference.fragments import Fragment
from toolkit.inference.informativeness import (
    Choice,
    Selection,
    load_selection,
    plot_fragments,
)


def selection() -> tuple[Selection, dict[str, np.ndarray]]:
    rng = np.random.default_rng(0)
    images = {f"e{i}": rng.random((48, 40)).astype(np.float32) for i in range(3)}
    frags = [Fragment.cut(images["e0"], (4, 5), 10, "e0"),
             Fragment.cut(images["e2"], (20, 8), (12, 9), "e2")]
    return Selection(tuple(frags), (0.69, 0.55), (0.41, 0.2), "informative",
                     {"seed": 7, "categories": ["K", "L"]}), images


def test_save_and_load_round_trip_exactly(tmp_path):
    sel, _ = selection()
    path = sel.save(tmp_path / "sel")
    assert path.name == "selection.json"
    back = load_selection(tmp_path / "sel")
    assert back == load_selection(path)
    assert [f.id for f in back.fragments] == [f.id for f in sel.fragments]
    for a, b in zip(back.fragments, sel.fragments, strict=True):
        np.testing.assert_array_equal(a.pixels, b.pixels)
        assert (a.origin, a.source, a.size) == (b.origin, b.source, b.size)
    assert back.thresholds == sel.thresholds and back.mi == sel.mi
    assert back.kind == "informative" and back.meta == {"seed": 7, "categories": ["K", "L"]}
    # Saving again gives the same bytes.
    before = {p.name: p.read_bytes() for p in (tmp_path / "sel").iterdir()}
    sel.save(tmp_path / "sel")
    assert {p.name: p.read_bytes() for p in (tmp_path / "sel").iterdir()} == before
    assert not [p for p in (tmp_path / "sel").iterdir() if p.name.endswith(".part")]


def test_from_choice_picks_the_chosen_candidates():
    sel, _ = selection()
    choice = Choice(np.array([1]), np.array([0.3]), np.array([0.05]), np.array([0.05]))
    picked = Selection.from_choice(sel.fragments, choice, "uninformative")
    assert picked.fragments == (sel.fragments[1],) and picked.thresholds == (0.3,)
    with pytest.raises(InputError, match="kind"):
        Selection(sel.fragments, sel.thresholds, sel.mi, "useful")
    with pytest.raises(InputError, match="one of each"):
        Selection(sel.fragments, (0.1,), sel.mi)


def rewrite(path, change) -> None:
    record = json.loads(path.read_text())
    change(record)
    path.write_text(json.dumps(record))


def error_of(path) -> str:
    with pytest.raises(InputError) as exc:
        load_selection(path)
    message = str(exc.value)
    assert "\n" not in message
    return message


def test_malformed_selections_raise_clear_errors(tmp_path):
    sel, _ = selection()
    js = sel.save(tmp_path)
    good = js.read_text()
    assert "not found" in error_of(tmp_path / "nowhere")
    js.write_text("{not json")
    message = error_of(js)
    assert str(js) in message and "not valid JSON" in message
    js.write_text(json.dumps({"format": "something else"}))
    assert "not a fragment selection" in error_of(js)
    js.write_text(good)
    rewrite(js, lambda r: r["fragments"][0].pop("threshold"))
    message = error_of(js)
    assert "fragment 0 lacks \"threshold\"" in message and str(js) in message
    js.write_text(good)
    rewrite(js, lambda r: r["fragments"][1].update(origin="top left"))
    assert "\"origin\"" in error_of(js)
    js.write_text(good)
    rewrite(js, lambda r: r.update(kind="useful"))
    assert "kind" in error_of(js)
    js.write_text(good)
    png = tmp_path / json.loads(good)["fragments"][1]["file"]
    data = png.read_bytes()
    png.unlink()
    assert "PNG not found" in error_of(js)
    png.write_bytes(data[:-3] + b"xyz")
    message = error_of(js)
    assert str(png) in message and "sha256 is" in message
    png.write_bytes(data)
    assert load_selection(js) == sel


def test_a_png_whose_pixels_changed_with_its_hash_updated_is_caught(tmp_path):
    from PIL import Image

    sel, _ = selection()
    js = sel.save(tmp_path)
    record = json.loads(js.read_text())
    png = tmp_path / record["fragments"][0]["file"]
    Image.fromarray(np.zeros((10, 10), dtype=np.uint16)).save(png)
    record["fragments"][0]["sha256"] = hashlib.sha256(png.read_bytes()).hexdigest()
    js.write_text(json.dumps(record))
    assert "pixels give id" in error_of(js)


def test_fragments_figure_is_written(tmp_path):
    sel, images = selection()
    fig = plot_fragments(sel, images, tmp_path / "fragments.png")
    data = (tmp_path / "fragments.png").read_bytes()
    assert data.startswith(b"\x89PNG")
    titles = [ax.get_title() for ax in fig.axes]
    assert "MI 0.410 bits\nthreshold 0.69" in titles
    # A missing source image leaves a note, not an error.
    plot_fragments(sel, {}, tmp_path / "bare.png")
    assert (tmp_path / "bare.png").is_file()

