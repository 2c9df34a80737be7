"""Images as the task shows them: 8-bit RGB(A), whatever the PNG's own depth."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from toolkit.experiment.session import _displayable


def test_16_bit_greyscale_fragments_keep_their_levels():
    ramp = (np.arange(64, dtype=np.uint32) * 1040).astype(np.uint16).reshape(8, 8)
    buffer = io.BytesIO()
    Image.fromarray(ramp).save(buffer, format="PNG")
    with Image.open(io.BytesIO(buffer.getvalue())) as img:
        assert img.mode.startswith("I")
        shown = np.asarray(_displayable(img))
    assert shown.shape == (8, 8, 3) and shown.dtype == np.uint8
    levels = shown[..., 0].ravel()
    assert np.all(np.diff(levels.astype(int)) >= 0) and levels[0] == 0 and levels[-1] > 250
    assert len(np.unique(levels)) > 50  # not clipped to white


def test_rgba_stays_rgba_and_rgb_stays_rgb():
    assert _displayable(Image.new("RGBA", (2, 2))).mode == "RGBA"
    assert _displayable(Image.new("RGB", (2, 2))).mode == "RGB"
    assert _displayable(Image.new("L", (2, 2))).mode == "RGB"
