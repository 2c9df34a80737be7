"""Small stimulus-set recipes that build in seconds: a tiny lineage, 48-pixel images.

Imported by the tests of this folder (not a conftest: ``conftest`` is the top-level one).
"""

from __future__ import annotations

from pathlib import Path

LINEAGE = """\
seed = 3
division_until = 1
[ancestor]
kind = "icosahedron"
[[generations]]
children = 2
cycles = 6
differentiate = 2
mutation = 6.0
[[generations]]
children = 5
cycles = 2
"""

SET = """\
name = "tiny"
seed = 7
lineage = "lineage.toml"
[[categories]]
name = "K"
category = "K"
exemplars = 4
train = 3
[[categories]]
name = "L"
exemplars = 4
train = 3
[rendering]
views_train = 2
views_test = 1
[rendering.scene]
width = 48
height = 48
samples = 0
[counterbalance]
blocks = 2
"""


def write_tiny(folder: Path, extra: str = "", body: str = SET, name: str = "tiny.toml"
               ) -> Path:
    """Write the tiny recipe (with ``extra`` TOML appended) into ``folder``; its path."""
    (folder / "lineage.toml").write_text(LINEAGE)
    path = folder / name
    path.write_text(body + extra)
    return path
