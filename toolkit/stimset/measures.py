"""What each image of a set shows, measured from its pixels: the object's size, place, light.

A recipe asks for a view, a size and a scene; what reaches the participant's eye is the
image. :func:`image_measures` reads it back from the rendered pixels and the object's mask
(pixels at least half covered by the object, distractors excluded) with
:func:`skimage.measure.regionprops`, so that a feature can be checked where it matters and
serve as a covariate in the analysis. The manifest records these per image, and every mesh
feature (:func:`toolkit.phylogenesis.features.measure`) per exemplar.

Luminance is relative luminance ``Y`` (Rec. 709 weights of linear-light RGB, the sRGB
encoding undone), 0 for black and 1 for the display's white: a property of the image file,
not of a particular monitor. RMS contrast is the standard deviation of ``Y`` over its mean in
the region (Pelli and Bex's definition, normalised so that it does not depend on overall
brightness).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toolkit.rendering.scene import Monitor

LUMINANCE_WEIGHTS = (0.2126, 0.7152, 0.0722)
"""Rec. 709 (sRGB) weights of linear red, green and blue in relative luminance."""

MEASURES: tuple[str, ...] = (
    "area_px", "size_px", "extent_px", "size_deg", "extent_deg", "x", "y",
    "object_luminance", "object_contrast", "background_luminance", "background_contrast",
)
"""The names :func:`image_measures` returns."""


def luminance(image: np.ndarray) -> np.ndarray:
    """(h, w) relative luminance in [0, 1] of an (h, w, 3 or 4) sRGB uint8 image."""
    from toolkit.rendering.textures import srgb_to_linear

    linear = srgb_to_linear(image[..., :3].astype(np.float64) / 255.0)
    return linear @ np.asarray(LUMINANCE_WEIGHTS)


def image_measures(image: np.ndarray, coverage: np.ndarray, monitor: Monitor
                   ) -> dict[str, Any]:
    """The object's size, place, luminance and contrast in one image, and the background's.

    Parameters
    ----------
    image : (h, w, 4) uint8
        The rendered RGBA image, top row first.
    coverage : (h, w) uint8
        How much of each pixel the object covers (255: fully).
    monitor : Monitor
        Converts pixels to degrees of visual angle (at the screen's centre).

    Returns
    -------
    dict
        ``area_px``: pixels of the object's mask; ``size_px``: its square root;
        ``extent_px``: the larger side of its bounding box; ``size_deg``, ``extent_deg``: the
        same in degrees; ``x``, ``y``: the mask's centroid in the scene's position
        coordinates (-1 to 1, image centre 0, +y up); ``object_luminance``,
        ``object_contrast``, ``background_luminance``, ``background_contrast``: mean relative
        luminance and RMS contrast (see the module docstring). Where the object (or, with a
        transparent backdrop, the background) covers no pixel its values are ``None``.
    """
    from skimage.measure import regionprops

    height, width = coverage.shape
    mask = coverage >= 128
    regions = np.where(mask, 1, np.where(image[..., 3] > 0, 2, 0)).astype(np.int32)
    props = {r.label: r for r in regionprops(regions, intensity_image=luminance(image))}
    out: dict[str, Any] = dict.fromkeys(MEASURES)
    out["area_px"] = int(mask.sum())
    thing = props.get(1)
    if thing is not None:
        top, left, bottom, right = thing.bbox
        out["size_px"] = float(np.sqrt(thing.area))
        out["extent_px"] = float(max(bottom - top, right - left))
        out["size_deg"] = monitor.degrees_for_pixels(out["size_px"])
        out["extent_deg"] = monitor.degrees_for_pixels(out["extent_px"])
        row, column = thing.centroid
        out["x"] = float((column + 0.5) / width * 2.0 - 1.0)
        out["y"] = float(1.0 - (row + 0.5) / height * 2.0)
    for label, name in ((1, "object"), (2, "background")):
        region = props.get(label)
        if region is not None:
            mean = float(region.intensity_mean)
            out[f"{name}_luminance"] = mean
            out[f"{name}_contrast"] = float(region.intensity_std) / mean if mean > 0 else 0.0
    return out


def image_similarity(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """How alike two renders of the same size look: structural similarity and silhouettes.

    Parameters
    ----------
    a, b : (h, w, 4) uint8
        RGBA images (alpha above half marks the object, as a transparent backdrop leaves it).

    Returns
    -------
    dict
        ``ssim``: the structural similarity of their luminance
        (:func:`skimage.metrics.structural_similarity`, Wang et al. 2004; 1 for equal images);
        ``silhouette_iou``: intersection over union of the two objects' masks (1 for equal
        outlines, 0 when they do not overlap).
    """
    from skimage.metrics import structural_similarity

    if a.shape != b.shape:
        raise ValueError(f"images of shapes {a.shape} and {b.shape}; expected the same shape")
    ssim = structural_similarity(luminance(a), luminance(b), data_range=1.0)
    ma, mb = a[..., 3] >= 128, b[..., 3] >= 128
    union = np.logical_or(ma, mb).sum()
    iou = np.logical_and(ma, mb).sum() / union if union else 1.0
    return {"ssim": float(ssim), "silhouette_iou": float(iou)}


def spread(values: Any) -> dict[str, float]:
    """How a category's values of a measure are distributed: the numbers a lab checks a
    size target by.

    Parameters
    ----------
    values : (k,) array_like of float
        k >= 4, not all equal.

    Returns
    -------
    dict
        ``mean``; ``cv``, the coefficient of variation; ``bimodality``, Sarle's coefficient
        (above 5/9 suggests two modes); ``modes_ratio``, the ratio of the medians of the two
        groups that split the sorted values with the least squared deviation (1-D k-means
        with k = 2, exact).
    """
    from toolkit.phylogenesis.selection import bimodality_coefficient

    x = np.sort(np.asarray(values, dtype=np.float64))
    k = len(x)
    total, squares = np.cumsum(x), np.cumsum(x * x)
    left = np.arange(1, k)  # the first group holds x[:left]
    sse_left = squares[left - 1] - total[left - 1] ** 2 / left
    right_sum, right_squares = total[-1] - total[left - 1], squares[-1] - squares[left - 1]
    sse_right = right_squares - right_sum**2 / (k - left)
    cut = int(left[np.argmin(sse_left + sse_right)])
    return {"mean": float(x.mean()), "cv": float(x.std(ddof=1) / x.mean()),
            "bimodality": bimodality_coefficient(x),
            "modes_ratio": float(np.median(x[cut:]) / np.median(x[:cut]))}


def measure_spread(stimuli: Any, measure: str = "size_px") -> dict[str, float] | None:
    """:func:`spread` of one of :data:`MEASURES` over these stimuli (by default the image
    size, ``size_px``: sqrt of the mask area); ``None`` when fewer than 4 images show their
    object or all have the same value."""
    values = [s.measures[measure] for s in stimuli if s.measures.get(measure) is not None]
    if len(values) < 4 or max(values) == min(values):
        return None
    return spread(values)
