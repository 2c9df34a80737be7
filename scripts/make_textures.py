"""Make the two example texture photographs the README renders with: bark and a field.

Usage: ``.venv/bin/python scripts/make_textures.py [OUT_FOLDER]`` (default
``stimuli/textures``) writes ``bark.jpg`` (an object's surface: ``embryo render --texture``)
and ``field.jpg`` (a backdrop: ``--bg-image``), 512 x 512 JPEGs.

They stand in for photographs a lab would use, so that the README's commands run as written;
both are the toolkit's own procedural textures (:func:`toolkit.rendering.textures.procedural`),
fixed seeds, so a rerun writes the same pixels. Bark is fractal noise in browns stretched
along the trunk (a strip of rows drawn out to the full height: vertical grain); the field is
the leafy canopy in grass colours.
"""

from __future__ import annotations

import sys
from pathlib import Path

from PIL import Image

from toolkit.rendering.textures import procedural

SIZE = 512


def bark() -> Image.Image:
    """Vertical grain: 1/8 of a brown noise texture's rows stretched to the full height."""
    noise = procedural("noise", SIZE, rng=11, scale=0.6,
                       colors=((48, 32, 22), (156, 120, 84)))
    return Image.fromarray(noise[: SIZE // 8]).resize((SIZE, SIZE), Image.Resampling.BICUBIC)


def field() -> Image.Image:
    """Leaves in the greens and straw of a meadow."""
    return Image.fromarray(procedural("leafy", SIZE, rng=12, scale=0.7,
                                      colors=((52, 64, 28), (176, 190, 96))))


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, make in (("bark", bark), ("field", field)):
        path = out / f"{name}.jpg"
        make().save(path, format="JPEG", quality=88, optimize=True)
        print(f"{path}: {path.stat().st_size // 1024} KiB")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("stimuli/textures"))
