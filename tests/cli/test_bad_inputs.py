"""Every subcommand over one shared corpus of bad inputs: one line, exit 2, nothing written.

The corpus holds malformed, binary and empty files, NaN and infinite coordinates, a folder
where a file belongs, a unicode path that does not exist, and bad numbers (NaN, infinite,
negative, huge, not a number). Each case runs ``embryo`` in this process and asserts exit
status 2, no traceback, one error line on stderr (argparse's usage errors too: the parser
prints no usage block), and a file tree exactly as it was.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

CORPUS: dict[str, bytes | None] = {
    # meshes
    "malformed.obj": b"v 1 2\nf 1 2 x\n",
    "binary.obj": bytes(range(256)) * 4,
    "empty.obj": b"",
    "nan.obj": b"v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n",
    "inf.obj": b"v inf 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n",
    "folder.obj": None,  # a folder where a file belongs
    # meshes that are readable but no start for growth (other commands take them)
    "open.grow.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n",
    "coincident.grow.obj": b"v 0 0 0\nv 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 3 2\nf 1 2 4\n"
                           b"f 1 4 3\nf 2 3 4\n",
    "nonmanifold.grow.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv -1 0 0\nv 0 -1 0\n"
                            b"v 0 0 -1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 1 5 6\n"
                            b"f 1 7 5\nf 1 6 7\nf 5 7 6\n",  # two tetrahedra, one vertex shared
    # settings files (TOML)
    "malformed.toml": b"[set\nname = \n",
    "binary.toml": b"\xff\xfe\x00\x89PNG\r\n",
    "empty.toml": b"",
    "wrongtype.toml": b"seed = \"seven\"\n",
    "folder.toml": None,
    # records (JSON) and shape spaces
    "malformed.json": b"{\"specimens\": [",
    "binary.json": b"\x89PNG\r\n\x1a\n\xff\xfe\x00",
    "empty.json": b"",
    "list.json": b"[1, 2, 3]\n",
    "binary.npz": bytes(range(256)),
    "empty.npz": b"",
    "binary.png": b"\x89PNG\r\n\x1a\nnot really",
}
FOLDERS = {  # stimulus-set and lineage folders whose record is bad
    "set-binary": b"\xff\xfe\x00binary",
    "set-empty": b"",
    "set-malformed": b"{\"format\": \"embryo-stimulus-set/1\", \"stimuli\": [",
    "set-wrongtype": b"{\"format\": \"embryo-stimulus-set/1\", \"name\": 3, \"stimuli\": 5}",
}
MISSING = "ünïcødé-€/nothing.obj"  # a unicode path that does not exist

MESHES = [n for n in CORPUS if n.endswith(".obj") and ".grow." not in n] + [MISSING]
GROW_STARTS = [n for n in CORPUS if ".grow." in n]
TOMLS = [n for n in CORPUS if n.endswith(".toml") and n != "empty.toml"] + ["ünïcødé-€.toml"]
"""Settings files: an empty one means all defaults, so it is bad only where content is
required (a stimulus-set recipe)."""
JSONS = [n for n in CORPUS if n.endswith(".json")] + ["folder.obj"]
SETS = [*FOLDERS, "folder.obj", "malformed.json", "ünïcødé-€"]
NUMBERS = ["nan", "inf", "-1", "1e300", "abc"]
INTEGERS = ["-1", "-5", "abc", "1.5"]
HUGE = "99999999999999999999"
"""Huge counts are tried only where they must be refused (elsewhere they are long work)."""


def cases() -> list[tuple[str, list[str]]]:
    """(id, argv) of every bad-input case; ``{c}`` is the corpus folder, ``{o}`` an output."""
    out: list[tuple[str, list[str]]] = []

    def add(name: str, *argv: str) -> None:
        out.append((name, list(argv)))

    good_mesh = "{c}/good.obj"
    for m in MESHES:
        add(f"grow --start {m}", "grow", "--start", f"{{c}}/{m}", "--cycles", "1",
            "--out", "{o}/e.obj")
        add(f"morph {m}", "morph", f"{{c}}/{m}", good_mesh, "--out", "{o}")
        add(f"pca fit {m}", "pca", "fit", f"{{c}}/{m}", good_mesh, "--out", "{o}/s.npz")
        add(f"print {m}", "print", f"{{c}}/{m}", "--out", "{o}")
        add(f"render {m}", "render", f"{{c}}/{m}", "--out", "{o}", "--jobs", "1")
        if m not in ("nan.obj", "inf.obj"):  # check reads them and reports (exit 1)
            add(f"check {m}", "check", f"{{c}}/{m}")
    for m in GROW_STARTS:
        add(f"grow --start {m}", "grow", "--start", f"{{c}}/{m}", "--cycles", "1",
            "--out", "{o}/e.obj")
        add(f"grow --count 2 --start {m}", "grow", "--count", "2", "--start", f"{{c}}/{m}",
            "--cycles", "1", "--jobs", "1", "--out", "{o}")
    for j in [*JSONS, "binary.png"]:
        add(f"grow --genotype {j}", "grow", "--genotype", f"{{c}}/{j}", "--out", "{o}/e.obj")
    for j in JSONS:
        add(f"select {j}", "select", f"{{c}}/{j}", "--category", "K", "--count", "3",
            "--out", "{o}")
        add(f"similarity {j}", "similarity", f"{{c}}/{j}", "--out", "{o}")
        add(f"pca fit --lineage {j}", "pca", "fit", "--lineage", f"{{c}}/{j}",
            "--out", "{o}/s.npz")
    for space in ("binary.npz", "empty.npz", "malformed.json", "folder.obj", MISSING):
        add(f"pca sample {space}", "pca", "sample", f"{{c}}/{space}", "--strip", "1",
            "--out", "{o}")
    for t in TOMLS:
        add(f"evolve {t}", "evolve", f"{{c}}/{t}", "--out", "{o}")
        add(f"build {t}", "build", f"{{c}}/{t}", "--out", "{o}", "--workers", "1")
        add(f"render --scene {t}", "render", good_mesh, "--scene", f"{{c}}/{t}",
            "--out", "{o}")
        add(f"select --target-file {t}", "select", "{c}/lineage", "--category", "K",
            "--count", "3", "--target-file", f"{{c}}/{t}", "--out", "{o}")
        add(f"run --config {t}", "run", "--participant", "P01", "--stimuli", "{c}/set-empty",
            "--config", f"{{c}}/{t}", "--data", "{o}")
        add(f"demo --recipe {t}", "demo", "--recipe", f"{{c}}/{t}", "--out", "{o}")
        add(f"demo --config {t}", "demo", "--config", f"{{c}}/{t}", "--out", "{o}")
        add(f"web --config {t}", "web", "{c}/set-empty", "--config", f"{{c}}/{t}", "--out",
            "{o}")
    for s in SETS:
        add(f"verify {s}", "verify", f"{{c}}/{s}")
        add(f"report {s}", "report", f"{{c}}/{s}", "--out", "{o}")
        add(f"assign {s}", "assign", f"{{c}}/{s}", "--participants", "2")
        add(f"run --stimuli {s}", "run", "--participant", "P01", "--stimuli", f"{{c}}/{s}",
            "--data", "{o}")
        add(f"fragments select {s}", "fragments", "select", f"{{c}}/{s}", "--out", "{o}")
        add(f"analyze --stimuli {s}", "analyze", "--data", "{c}", "--stimuli", f"{{c}}/{s}",
            "--fragments", "{c}/malformed.json", "--out", "{o}")
        add(f"web {s}", "web", f"{{c}}/{s}", "--out", "{o}")
        add(f"serve {s}", "serve", f"{{c}}/{s}", "--data", "{o}")
    for site in ("site-malformed", "site-list", "site-bare"):
        add(f"serve {site}", "serve", f"{{c}}/{site}", "--data", "{o}")
    for v in INTEGERS:
        add(f"web --slots {v}", "web", "{c}/set-empty", "--slots", v, "--out", "{o}")
        add(f"serve --port {v}", "serve", "{c}/site-bare", "--port", v, "--data", "{o}")
    add("serve --port 70000", "serve", "{c}/site-bare", "--port", "70000", "--data", "{o}")
    for texture in ("binary.png", "empty.json", "folder.obj", MISSING):
        add(f"render --texture {texture}", "render", good_mesh, "--texture",
            f"{{c}}/{texture}", "--out", "{o}", "--jobs", "1")
    bad = {  # the values each number option must refuse
        "region": ["nan", "inf", "abc"], "radius": ["nan", "inf", "-1", "0", "abc"],
        "size": [*NUMBERS, "0"], "wall": ["nan", "inf", "-1", "abc"],
        "weights": ["nan", "inf", "1e300", "abc"],
    }
    for v in bad["region"]:
        add(f"morph --region {v}", "morph", good_mesh, good_mesh, "--region", v, "0", "0", "1",
            "--out", "{o}")
    for v in bad["radius"]:
        add(f"morph --region radius {v}", "morph", good_mesh, good_mesh, "--region", "0", "0",
            "0", v, "--out", "{o}")
    for v in bad["size"]:
        add(f"print --size-mm {v}", "print", good_mesh, "--size-mm", v, "--out", "{o}")
    for v in bad["wall"]:
        add(f"print --min-wall-mm {v}", "print", good_mesh, "--min-wall-mm", v, "--out", "{o}")
    for v in bad["weights"]:
        add(f"pca sample --weights {v}", "pca", "sample", "{c}/space.npz", "--strip", "1",
            "--weights", v, "--out", "{o}")
    for v in NUMBERS:
        add(f"render --fov {v}", "render", good_mesh, "--fov", v, "--out", "{o}")
        add(f"render --distance {v}", "render", good_mesh, "--distance", v, "--out", "{o}")
        add(f"render --fill {v}", "render", good_mesh, "--fill", v, "--out", "{o}")
        add(f"render --px-per-unit {v}", "render", good_mesh, "--px-per-unit", v,
            "--out", "{o}")
        add(f"select --tolerance {v}", "select", "{c}/lineage", "--category", "K",
            "--count", "3", "--tolerance", v, "--out", "{o}")
        add(f"analyze --alpha {v}", "analyze", "--data", "{c}", "--stimuli", "{c}/set-empty",
            "--fragments", "{c}/malformed.json", "--alpha", v, "--out", "{o}")
        add(f"pca sample --spread {v}", "pca", "sample", "{c}/space.npz", "--count", "2",
            "--spread", v, "--out", "{o}")
    for t in ("empty.toml",):
        add(f"build {t}", "build", f"{{c}}/{t}", "--out", "{o}", "--workers", "1")
        add(f"demo --recipe {t}", "demo", "--recipe", f"{{c}}/{t}", "--out", "{o}")
    for name, *argv in (
        ("morph --steps", "morph", good_mesh, good_mesh, "--out", "{o}", "--steps"),
        ("pca sample --count", "pca", "sample", "{c}/space.npz", "--out", "{o}", "--count"),
        ("pca sample --strip", "pca", "sample", "{c}/space.npz", "--out", "{o}", "--strip"),
        ("render --width", "render", good_mesh, "--out", "{o}", "--width"),
        ("evolve --seed", "evolve", "{c}/good.toml", "--out", "{o}", "--seed"),
        ("grow --seed", "grow", "--cycles", "1", "--out", "{o}/e.obj", "--seed"),
        ("grow --member", "grow", "--cycles", "1", "--out", "{o}/e.obj", "--member"),
    ):
        add(f"{name} {HUGE}", *argv, HUGE)
    for v in INTEGERS:
        add(f"grow --seed {v}", "grow", "--seed", v, "--cycles", "1", "--out", "{o}/e.obj")
        add(f"grow --member {v}", "grow", "--member", v, "--cycles", "1", "--out", "{o}/e.obj")
        add(f"grow --cycles {v}", "grow", "--cycles", v, "--out", "{o}/e.obj")
        add(f"grow --count {v}", "grow", "--count", v, "--cycles", "1", "--out", "{o}")
        add(f"grow --jobs {v}", "grow", "--count", "2", "--jobs", v, "--cycles", "1",
            "--out", "{o}")
        add(f"evolve --seed {v}", "evolve", "{c}/good.toml", "--seed", v, "--out", "{o}")
        add(f"morph --steps {v}", "morph", good_mesh, good_mesh, "--steps", v, "--out", "{o}")
        add(f"print --smooth {v}", "print", good_mesh, "--smooth", v, "--out", "{o}")
        add(f"render --width {v}", "render", good_mesh, "--width", v, "--out", "{o}")
        add(f"render --samples {v}", "render", good_mesh, "--samples", v, "--out", "{o}")
        add(f"select --count {v}", "select", "{c}/lineage", "--category", "K", "--count", v,
            "--out", "{o}")
        add(f"pca sample --strip {v}", "pca", "sample", "{c}/space.npz", "--strip", v,
            "--out", "{o}")
        add(f"pca sample --count {v}", "pca", "sample", "{c}/space.npz", "--count", v,
            "--out", "{o}")
        add(f"build --workers {v}", "build", "{c}/good.toml", "--workers", v, "--out", "{o}")
        add(f"assign --participants {v}", "assign", "{c}/set-empty", "--participants", v)
        for option in ("--max-run", "--exemplar-gap"):
            add(f"assign {option} {v}", "assign", "{c}/set-empty", "--participants", "2",
                option, v)
        add(f"run --session {v}", "run", "--participant", "P01", "--stimuli", "{c}/set-empty",
            "--session", v, "--data", "{o}")
        add(f"fragments select --k {v}", "fragments", "select", "{c}/set-empty", "--k", v,
            "--out", "{o}")
        add(f"demo --participants {v}", "demo", "--participants", v, "--out", "{o}")
    for name, flag in (("pca sample --strip 0", "--strip"), ("pca sample --count 0", "--count")):
        add(name, "pca", "sample", "{c}/space.npz", flag, "0", "--out", "{o}")
    add("pca sample --strip 1 --weights 1e300 (overflows)", "pca", "sample", "{c}/space.npz",
        "--strip", "1", "--weights", "1e300", "--out", "{o}")
    add("morph --steps 10**12 (huge)", "morph", good_mesh, good_mesh, "--steps",
        "1000000000000", "--out", "{o}")
    add("fragments select --sizes abc", "fragments", "select", "{c}/set-empty", "--sizes",
        "abc", "--out", "{o}")
    for v in ("-0.1", "1", "nan"):
        add(f"fragments select --min-std {v}", "fragments", "select", "{c}/set-empty",
            "--min-std", v, "--out", "{o}")
    for target in ("{c}/good.obj", "{c}/good.obj/sub"):  # an output folder that is a file
        for argv in (["morph", good_mesh, good_mesh], ["print", good_mesh],
                     ["render", good_mesh], ["evolve", "{c}/good.toml"],
                     ["similarity", "{c}/lineage"], ["pca", "sample", "{c}/space.npz",
                                                     "--strip", "1"]):
            add(f"{argv[0]} --out {target.replace('{c}/', '')}", *argv, "--out", target)
    add("print --out over its input", "print", good_mesh, "--out", "{c}")
    return out


CASES = cases()


def _mesh_text() -> str:
    from toolkit.io.mesh import obj_text
    from toolkit.mesh import icosahedron

    return obj_text(icosahedron())


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bad inputs, beside a few good ones the bad settings are applied to."""
    from toolkit.mesh import icosahedron
    from toolkit.shapespace.pca import fit

    root = tmp_path_factory.mktemp("bad-inputs") / "corpus"
    root.mkdir()
    for name, data in CORPUS.items():
        if data is None:
            (root / name).mkdir()
        else:
            (root / name).write_bytes(data)
    for name, manifest in FOLDERS.items():
        (root / name).mkdir()
        (root / name / "manifest.json").write_bytes(manifest)
    (root / "ünïcødé-€").mkdir()
    for name, record in (("site-malformed", b"{\"format\": "), ("site-list", b"[1]"),
                         ("site-bare", b"{\"format\": \"embryo-site/1\", \"files\": {}}")):
        (root / name).mkdir()
        (root / name / "study.json").write_bytes(record)
    ico = icosahedron()
    (root / "good.obj").write_text(_mesh_text())
    (root / "good.toml").write_text("seed = 1\n[[generations]]\nchildren = 2\ncycles = 2\n")
    lineage = root / "lineage"
    lineage.mkdir()
    (lineage / "lineage.json").write_text(json.dumps({"specimens": []}))
    meshes = [ico.with_vertices(ico.vertices * (1 + 0.1 * i)) for i in range(3)]
    meshes[1] = meshes[1].with_vertices(meshes[1].vertices * [1.0, 1.3, 1.0])
    fit(meshes).save(root / "space.npz")
    return root


def tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for a folder)."""
    return {p.relative_to(root).as_posix(): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


def error_lines(err: str) -> list[str]:
    """The lines on stderr (a usage error is one line, like any other bad input)."""
    return err.strip().splitlines()


@pytest.mark.parametrize("argv", [pytest.param(argv, id=name) for name, argv in CASES])
def test_bad_input_gets_one_line_exit_2_and_changes_nothing(cli, corpus, argv):
    out = corpus.parent / "out"
    before = tree(corpus.parent)
    args = [a.replace("{c}", str(corpus)).replace("{o}", str(out)) for a in argv]
    status, stdout, err = cli(*args)
    assert "Traceback" not in err and "Traceback" not in stdout, err
    lines = error_lines(err)
    assert status == 2, f"exit {status}: {err or stdout}"
    assert len(lines) == 1 and "error:" in lines[0], err
    assert tree(corpus.parent) == before, "the file tree changed"
