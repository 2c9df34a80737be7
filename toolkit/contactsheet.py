"""Contact sheets: a labelled grid of pictures of meshes, for looking at many objects at once.

Until the moderngl renderer exists, pictures come from :func:`preview`, a small flat-shaded
painter's-algorithm rasterizer in Pillow: no OpenGL, deterministic, good enough to judge shape.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from toolkit.mesh import Mesh

LIGHT = np.array([-0.5, 0.6, 0.62])
"""Direction toward the light: from the top left, in front (as in the paper's Figure 2A)."""


def _view_rotation(azimuth: float, elevation: float) -> np.ndarray:
    az, el = np.radians(azimuth), np.radians(elevation)
    rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    # Camera looks along -y after rotation; tilt about x for elevation. Rows map world to view
    # coordinates (x right, y up, z toward the viewer).
    rx = np.array([[1, 0, 0], [0, np.cos(el), -np.sin(el)], [0, np.sin(el), np.cos(el)]])
    to_view = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float64)
    return rx @ to_view @ rz


def preview(mesh: Mesh, size: int = 256, azimuth: float = 30.0, elevation: float = 20.0,
            color: tuple[int, int, int] = (214, 180, 140),
            background: tuple[int, int, int] = (255, 255, 255)) -> Image.Image:
    """A shaded picture of ``mesh``, centred and scaled to fill ``size`` pixels.

    Parameters
    ----------
    mesh : Mesh
        Closed, outward-wound mesh (back faces are culled).
    size : int
        Width and height of the square picture, pixels.
    azimuth, elevation : float
        Viewing direction, degrees.
    """
    scale = 2  # supersampling for smooth edges
    v = (np.asarray(mesh.vertices) - mesh.vertices.mean(axis=0)) @ _view_rotation(
        azimuth, elevation).T
    radius = float(np.abs(v[:, :2]).max()) or 1.0
    px = size * scale
    xy = np.empty((len(v), 2))
    xy[:, 0] = px / 2 + v[:, 0] / radius * px * 0.46
    xy[:, 1] = px / 2 - v[:, 1] / radius * px * 0.46
    tri = v[mesh.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True).clip(1e-300)
    front = normal[:, 2] > 0
    light = LIGHT / np.linalg.norm(LIGHT)
    shade = 0.25 + 0.75 * (normal @ light).clip(0.0)
    order = np.flatnonzero(front)[np.argsort(tri[front, :, 2].mean(axis=1), kind="stable")]
    image = Image.new("RGB", (px, px), background)
    draw = ImageDraw.Draw(image)
    rgb = (np.array(color)[None, :] * shade[:, None]).round().astype(int)
    for f in order:
        fill = tuple(int(c) for c in rgb[f])
        draw.polygon([tuple(p) for p in xy[mesh.faces[f]].tolist()], fill=fill, outline=fill)
    return image.resize((size, size), Image.Resampling.LANCZOS)


def contact_sheet(images: Sequence[Image.Image], labels: Sequence[str] | None = None,
                  columns: int | None = None, title: str | None = None) -> Image.Image:
    """A grid of ``images`` (all the same size), each with its label underneath.

    Parameters
    ----------
    images : sequence of PIL.Image.Image
        The pictures, in reading order.
    labels : sequence of str, optional
        One caption per picture.
    columns : int, optional
        Pictures per row; about square by default.
    title : str, optional
        A line of text above the grid.
    """
    if not images:
        raise ValueError("contact_sheet needs at least one image")
    columns = columns or int(np.ceil(np.sqrt(len(images))))
    rows = int(np.ceil(len(images) / columns))
    w, h = images[0].size
    font = ImageFont.load_default()
    caption = 16 if labels else 0
    top = 22 if title else 0
    sheet = Image.new("RGB", (columns * w, top + rows * (h + caption)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((6, 4), title, fill=(0, 0, 0), font=font)
    for i, img in enumerate(images):
        x, y = (i % columns) * w, top + (i // columns) * (h + caption)
        sheet.paste(img.convert("RGB"), (x, y))
        if labels:
            draw.text((x + 4, y + h + 2), labels[i], fill=(40, 40, 40), font=font)
    return sheet
