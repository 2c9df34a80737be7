"""Lighting that gives an object a chosen luminance and contrast in its image.

A category's ``luminance`` and ``contrast`` targets (:class:`toolkit.stimset.recipe.Source`)
give each exemplar the mean relative luminance and the RMS contrast its images should show,
measured as :func:`toolkit.stimset.measures.image_measures` measures them. They are reached
through the scene's lighting, which leaves the backdrop as it is:

- the *share* of the light that is directional rather than ambient sets how deep the shading
  is, so the contrast (which does not depend on overall brightness);
- the *strength* of all of it (ambient, every lamp and the highlights together) sets the
  luminance.

Each is found by Brent's method (:func:`scipy.optimize.brentq`) on renders of the image
itself, the contrast first at the recipe's own strength, then the luminance at that share.
Where a target lies beyond what the allowed lighting gives (the ranges of
:class:`~toolkit.rendering.scene.Lighting` and :class:`~toolkit.rendering.scene.Light`), the
nearest end is used and the image is measured as it is: the manifest records the target
beside what the image shows.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from toolkit.mesh import Mesh
from toolkit.rendering.scene import Lighting, Scene

_AMBIENT_MOST, _INTENSITY_MOST = 2.0, 10.0
"""The upper ends of Lighting.ambient and Light.intensity."""


def _total(base: Lighting) -> float:
    """All of ``base``'s light: ambient and every lamp."""
    return base.ambient + sum(lamp.intensity for lamp in base.lights)


def lighting(base: Lighting, strength: float, share: float) -> Lighting:
    """``base`` with its total light times ``strength``, a fraction ``share`` of it from the
    lamps (split among them as in ``base``, evenly if they are all off) and the rest
    ambient. Highlights follow the lamps. ``strength`` 1 and ``share``
    :func:`directional_share` give ``base`` back."""
    total = _total(base)
    directional = strength * share * total
    # min(): the brightest light fit_lighting allows sits on these bounds, up to rounding.
    return replace(base, ambient=min(strength * (1.0 - share) * total, _AMBIENT_MOST),
                   lights=tuple(replace(lamp, intensity=min(directional * w, _INTENSITY_MOST))
                                for lamp, w in zip(base.lights, _weights(base), strict=True)))


def _weights(base: Lighting) -> list[float]:
    """Each lamp's part of the lamps' light in ``base`` (equal parts if all are off)."""
    lamps = sum(lamp.intensity for lamp in base.lights)
    return [lamp.intensity / lamps if lamps > 0 else 1.0 / len(base.lights)
            for lamp in base.lights]


def directional_share(base: Lighting) -> float:
    """The fraction of ``base``'s light that comes from its lamps."""
    total = _total(base)
    return (total - base.ambient) / total if total > 0 else 0.0


def fit_lighting(mesh: Mesh, scene: Scene, luminance: float | None = None,
                 contrast: float | None = None) -> tuple[Scene, dict[str, Any]]:
    """``scene`` relit so that ``mesh``'s image has the object ``luminance`` and
    ``contrast`` asked for (either may be None: left as the scene gives it).

    Parameters
    ----------
    mesh : Mesh
    scene : Scene
        Its lighting is the starting point; nothing else changes.
    luminance : float, optional
        Mean relative luminance of the object's pixels, 0 to 1.
    contrast : float, optional
        RMS contrast of the object's pixels (standard deviation over mean luminance).

    Returns
    -------
    Scene, dict
        The relit scene, and a record: the targets, the ``strength`` and ``share`` used, and
        ``beyond`` (the measures whose target lay beyond the allowed lighting).

    Raises
    ------
    ValueError
        If the object covers no pixel of the image, the scene has no light at all, or a
        contrast is asked of a scene without lamps.
    """
    from scipy.optimize import brentq

    from toolkit.rendering.renderer import render
    from toolkit.stimset.measures import image_measures

    base = scene.lighting
    total = _total(base)
    if total <= 0 or (contrast is not None and not base.lights):
        raise ValueError("a luminance or contrast target needs a lit scene (and a contrast "
                         "at least one lamp)")
    strength, share = 1.0, directional_share(base)
    beyond: list[str] = []

    renders: dict[tuple[float, float], dict[str, Any]] = {}

    def measured(name: str, s: float, w: float) -> float:
        # Kept per lighting: brentq evaluates the bracket's ends again after solve has.
        if (s, w) not in renders:
            rendering = render(mesh, replace(scene, lighting=lighting(base, s, w)))
            renders[s, w] = image_measures(rendering.image, rendering.coverage,
                                           scene.size.monitor)
        value = renders[s, w][f"object_{name}"]
        if value is None:
            raise ValueError("the object covers no pixel of the image; nothing to light")
        return float(value)

    def solve(name: str, target: float, f: Any, low: float, high: float) -> float:
        at_low, at_high = f(low) - target, f(high) - target
        if at_low * at_high > 0:  # beyond reach: the nearer end
            beyond.append(name)
            return low if abs(at_low) < abs(at_high) else high
        return float(brentq(lambda x: f(x) - target, low, high,
                            xtol=1e-4 * max(high, 1.0), maxiter=40))

    if contrast is not None:
        share = solve("contrast", contrast, lambda w: measured("contrast", strength, w),
                      0.0, 1.0)
    if luminance is not None:
        # The strongest light the scene's ranges allow at this share: ambient and the
        # brightest lamp each within their bounds.
        brightest = max(_weights(base), default=0.0)
        most = min(_AMBIENT_MOST / max((1.0 - share) * total, 1e-12),
                   _INTENSITY_MOST / max(share * brightest * total, 1e-12))
        strength = solve("luminance", luminance,
                         lambda s: measured("luminance", s, share), 0.0, most)
    record = {"luminance": luminance, "contrast": contrast, "strength": strength,
              "share": share, "beyond": beyond}
    return replace(scene, lighting=lighting(base, strength, share)), record
