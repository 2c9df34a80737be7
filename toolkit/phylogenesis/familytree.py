"""The family-tree figure, drawn like the paper's Figure 3.

One row per generation, a rendered thumbnail per specimen, a line from each parent to each
child, and a coloured frame marking each specimen's category, with a legend. Leaves are spaced
evenly and every parent sits centred over its children.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from toolkit.phylogenesis.lineage import Lineage

PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127)]
"""Frame colours of the categories, in order (matplotlib's tab10, as in the dendrogram)."""


def layout(lineage: Lineage) -> dict[str, float]:
    """x position (in leaf slots) of every specimen: leaves in tree order, parents centred."""
    x: dict[str, float] = {}
    next_leaf = [0.0]

    def place(specimen_id: str) -> float:
        children = lineage.children(specimen_id)
        if not children:
            x[specimen_id] = next_leaf[0]
            next_leaf[0] += 1.0
        else:
            x[specimen_id] = float(np.mean([place(c.id) for c in children]))
        return x[specimen_id]

    for root in (s for s in lineage.specimens if s.parent is None):
        place(root.id)
    return x


def family_tree(lineage: Lineage, path: str | Path, thumbnail: int = 0,
                title: str = "") -> Path:
    """Draw the family tree of ``lineage`` into the PNG ``path``.

    Parameters
    ----------
    lineage : Lineage
    path : path-like
    thumbnail : int
        Side of each thumbnail, pixels (0: chosen so the figure is at most ~4000 px wide).
    title : str
    """
    from PIL import Image, ImageDraw, ImageFont

    from toolkit.io import atomic_path
    from toolkit.rendering.renderer import Renderer
    from toolkit.rendering.scene import Background, Scene, Size

    x = layout(lineage)
    slots = max(x.values()) + 1.0
    size = thumbnail or int(np.clip(4000 / slots, 40, 160))
    gap = max(4, size // 8)
    first = min(s.generation for s in lineage.specimens)  # G0, or G1 when founders start it
    generations = max(s.generation for s in lineage.specimens) - first + 1
    margin, row_gap, top = 60, size // 2 + 20, 40 if title else 16
    width = int(margin + slots * (size + gap) + gap)
    height = int(top + generations * (size + row_gap) + 40)
    sheet = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default()
    category_of = {m: name for name, members in lineage.categories.items() for m in members}
    colors = {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(lineage.categories)}

    def box(s_id: str, generation: int) -> tuple[int, int]:
        left = int(margin + gap + x[s_id] * (size + gap))
        return left, top + (generation - first) * (size + row_gap)

    for s in lineage.specimens:  # lines first, under the pictures
        if s.parent is not None:
            (px, py), (cx, cy) = box(s.parent, s.generation - 1), box(s.id, s.generation)
            draw.line([(px + size // 2, py + size), (cx + size // 2, cy)], fill=(150, 150, 150),
                      width=1)
    scene = Scene(width=size * 2, height=size * 2, size=Size(fill=0.9),
                  background=Background(color=(255, 255, 255)))
    with Renderer() as renderer:
        for s in lineage.specimens:
            image = Image.fromarray(renderer.render(s.mesh, scene).image[..., :3])
            left, y = box(s.id, s.generation)
            sheet.paste(image.resize((size, size), Image.Resampling.LANCZOS), (left, y))
            if s.id in category_of:
                draw.rectangle([left - 2, y - 2, left + size + 1, y + size + 1],
                               outline=colors[category_of[s.id]], width=2)
    for g in range(generations):
        draw.text((8, top + g * (size + row_gap) + size // 2 - 6), f"G{first + g}",
                  fill=(0, 0, 0), font=font)
    legend_x = margin
    for name, color in colors.items():
        draw.rectangle([legend_x, height - 26, legend_x + 12, height - 14], outline=color,
                       width=3)
        label = f"category {name} ({len(lineage.categories[name])})"
        draw.text((legend_x + 18, height - 27), label, fill=(0, 0, 0), font=font)
        legend_x += 24 + int(draw.textlength(label, font=font)) + 20
    if title:
        draw.text((8, 10), title, fill=(0, 0, 0), font=font)
    path = Path(path)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return path
