"""Strips of shapes, like the paper's Figures 5 (morphs) and 6 (principal components)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from toolkit.mesh import Mesh


def strip(meshes: Sequence[Mesh], labels: Sequence[str], path: str | Path, title: str = "",
          size: int = 160, columns: int | None = None) -> Path:
    """Render ``meshes`` side by side (same viewpoint and scale) into the PNG ``path``.

    All shapes are drawn at one common scale, that of the largest, so that size differences
    along a strip show.
    """
    import numpy as np
    from PIL import Image

    from toolkit.contactsheet import contact_sheet
    from toolkit.io import atomic_path
    from toolkit.rendering.renderer import Renderer
    from toolkit.rendering.scene import Background, Scene, Size

    radii = [float(np.linalg.norm(m.vertices - (m.bounds[0] + m.bounds[1]) / 2, axis=1).max())
             for m in meshes]
    largest = max(radii)
    images = []
    with Renderer() as renderer:
        for mesh, radius in zip(meshes, radii, strict=True):
            scene = Scene(width=size * 2, height=size * 2,
                          size=Size(fill=0.9 * radius / largest),
                          background=Background(color=(255, 255, 255)))
            image = renderer.render(mesh, scene).image[..., :3]
            images.append(Image.fromarray(image).resize((size, size), Image.Resampling.LANCZOS))
    sheet = contact_sheet(images, list(labels), columns=columns or len(images), title=title)
    path = Path(path)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return path
