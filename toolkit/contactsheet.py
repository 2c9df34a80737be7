"""Contact sheets: a labelled grid of pictures, for looking at many objects at once."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont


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
