"""What a trial image shows: the frozen description of view, size, light, surface and backdrop.

A :class:`Scene` is a tree of parameter objects (:mod:`toolkit.params`) and round-trips through
TOML/JSON; an unknown key or a value out of range is reported by its dotted name. Directions of
lights are in *view* space (x right, y up, z toward the viewer), so the default light comes
from the top left of the picture whatever the viewpoint, as in the paper's Figure 2A.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, ClassVar

from toolkit.errors import InputError
from toolkit.params import Params, choice, number
from toolkit.rendering.textures import KINDS, Color

TEXTURES = KINDS
"""The procedural textures a material or background can use."""


class SceneError(InputError):
    """A scene setting that is unknown, missing, of the wrong type, or out of range."""


@dataclass(frozen=True)
class _Settings(Params):
    NOUN: ClassVar[str] = "setting"
    ERROR: ClassVar[type[InputError]] = SceneError


def _check_color(name: str, value: Any) -> None:
    if len(value) != 3 or not all(isinstance(c, int) and 0 <= c <= 255 for c in value):
        raise SceneError(f"setting '{name}' = {list(value)!r}; expected [r, g, b] integers "
                         "0..255")


def _check_direction(name: str, value: Any) -> None:
    if len(value) != 3 or not any(abs(float(c)) > 0 for c in value):
        raise SceneError(f"setting '{name}' = {list(value)!r}; expected a non-zero 3-vector")


@dataclass(frozen=True)
class Monitor(_Settings):
    """The display and how far the subject sits from it (for sizes in degrees)."""

    width_px: int = number(1920, 1, 100000, "horizontal resolution, pixels")
    width_cm: float = number(53.0, 1.0, 1000.0, "width of the visible image, cm")
    distance_cm: float = number(57.0, 1.0, 10000.0, "eye-to-screen distance, cm")

    def pixels_for_degrees(self, degrees: float) -> float:
        """Pixels spanned by ``degrees`` of visual angle at the screen's centre."""
        cm = 2.0 * self.distance_cm * math.tan(math.radians(degrees) / 2.0)
        return cm * self.width_px / self.width_cm

    def degrees_for_pixels(self, pixels: float) -> float:
        """Visual angle, degrees, of ``pixels`` centred on the screen (inverse of
        :meth:`pixels_for_degrees`)."""
        cm = pixels * self.width_cm / self.width_px
        return math.degrees(2.0 * math.atan(cm / (2.0 * self.distance_cm)))


@dataclass(frozen=True)
class View(_Settings):
    """Where the camera looks from: it orbits the object's centre, looking at it.

    ``azimuth`` turns about the object's vertical (y) axis, ``elevation`` raises the camera,
    ``roll`` turns the picture about the line of sight; ``distance`` is in units of the
    object's radius, ``fov`` the vertical field of view.
    """

    azimuth: float = number(30.0, -360.0, 360.0, "degrees about the vertical axis")
    elevation: float = number(15.0, -90.0, 90.0, "degrees above the horizontal")
    roll: float = number(0.0, -360.0, 360.0, "degrees about the line of sight")
    distance: float = number(4.0, 1.05, 1000.0, "camera distance, object radii")
    fov: float = number(30.0, 1.0, 120.0, "vertical field of view, degrees")


@dataclass(frozen=True)
class Size(_Settings):
    """How big the object appears.

    By default the object is scaled to a largest extent in the image: ``pixels``, or
    ``degrees`` of visual angle (converted with ``monitor``); with neither, ``fill`` of the
    smaller side of the image. Alternatively the object keeps its own size: a fixed world
    scale of ``pixels_per_unit`` (or ``degrees_per_unit``) per unit of its mesh coordinates at
    its centre, so that a larger object makes a larger image.
    """

    pixels: float = number(0.0, 0.0, 16384.0, "largest extent, pixels (0: not given)")
    degrees: float = number(0.0, 0.0, 170.0, "largest extent, degrees of visual angle")
    fill: float = number(0.7, 0.01, 1.0, "largest extent as a fraction of the image")
    pixels_per_unit: float = number(0.0, 0.0, 1e9, "world scale, pixels per mesh unit")
    degrees_per_unit: float = number(0.0, 0.0, 1e6, "world scale, degrees per mesh unit")
    monitor: Monitor = Monitor()

    EXTENTS: ClassVar[tuple[str, ...]] = ("pixels", "degrees")
    """The settings that fix the largest extent in the image."""
    SCALES: ClassVar[tuple[str, ...]] = ("pixels_per_unit", "degrees_per_unit")
    """The settings that fix a world scale instead."""

    def __post_init__(self) -> None:
        super().__post_init__()
        given = self.given()
        if len(given) > 1:
            raise SceneError(f"size settings {' and '.join(given)} are both given; expected "
                             f"at most one of {', '.join(self.EXTENTS + self.SCALES)} "
                             "(or fill alone)")

    def given(self, names: tuple[str, ...] | None = None) -> list[str]:
        """Which of ``names`` (default: every extent and scale setting) are set."""
        return [n for n in (names or self.EXTENTS + self.SCALES) if getattr(self, n) > 0]

    def in_pixels(self, width: int, height: int) -> float:
        """The requested largest extent in pixels for a ``width`` x ``height`` image (not
        defined at a world scale: see :meth:`scale_in_pixels`)."""
        if self.pixels > 0:
            return self.pixels
        if self.degrees > 0:
            return self.monitor.pixels_for_degrees(self.degrees)
        return self.fill * min(width, height)

    def scale_in_pixels(self) -> float | None:
        """Image pixels per mesh unit at a world scale; ``None`` when the extent is set."""
        if self.pixels_per_unit > 0:
            return self.pixels_per_unit
        if self.degrees_per_unit > 0:
            # Degrees per unit are read at the screen's centre, like degrees of extent.
            return self.monitor.pixels_for_degrees(self.degrees_per_unit)
        return None


@dataclass(frozen=True)
class Light(_Settings):
    """A directional light; ``direction`` points toward the light, in view space."""

    direction: tuple[float, float, float] = (-0.55, 0.6, 0.6)
    intensity: float = number(0.85, 0.0, 10.0, "strength relative to white")
    color: Color = (255, 255, 255)

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_direction("direction", self.direction)
        _check_color("color", self.color)


@dataclass(frozen=True)
class Lighting(_Settings):
    """Ambient light plus directional lights, Lambert diffuse with Blinn-Phong highlights."""

    ambient: float = number(0.22, 0.0, 2.0, "ambient light relative to white")
    lights: tuple[Light, ...] = (Light(),)
    specular: float = number(0.12, 0.0, 2.0, "strength of highlights")
    shininess: float = number(24.0, 1.0, 1024.0, "Blinn-Phong exponent (sharpness)")

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.lights) > 8:
            raise SceneError(f"setting 'lights' has {len(self.lights)} lights; expected at "
                             "most 8")


@dataclass(frozen=True)
class _Surface(_Settings):
    """What materials and backgrounds share: a colour, or a procedural or image texture
    repeating every ``tile`` image pixels."""

    kind: str = "solid"
    color: Color = (128, 128, 128)
    image: str = ""
    tile: float = number(160.0, 4.0, 16384.0, "texture repeat, image pixels")
    seed: int = number(0, 0, 2**32 - 1, "seed of a procedural texture")

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_color("color", self.color)
        if self.kind == "image" and not self.image:
            raise SceneError("setting 'image' is empty; kind 'image' needs the path of an "
                             "image file")


@dataclass(frozen=True)
class Material(_Surface):
    """The object's surface: a solid colour, a procedural texture, or an image texture.

    Textures are mapped without texture coordinates (triplanar projection in the object's
    own frame), ``tile`` pixels per repeat at the object's size in the image, so that an
    object and a background with the same texture and tile have the same texture scale.
    """

    kind: str = choice("solid", ("solid", *TEXTURES, "image"), "surface kind")
    color: Color = (205, 170, 125)


@dataclass(frozen=True)
class Background(_Surface):
    """What lies behind the object: a colour, a procedural or image texture, or nothing.

    Textures tile the image at ``tile`` pixels per repeat; an ``image`` is scaled to cover
    the picture; ``transparent`` leaves alpha 0 around the object.
    """

    kind: str = choice("solid", ("solid", *TEXTURES, "image", "transparent"), "backdrop kind")


@dataclass(frozen=True)
class Distractors(_Settings):
    """Other objects in the scene (camouflage clutter): smooth random blobs of the same
    surface, placed, turned and sized at random from ``seed``."""

    count: int = number(0, 0, 64, "number of distractor objects")
    seed: int = number(0, 0, 2**32 - 1, "seed of their shapes and places")
    size: float = number(0.8, 0.05, 4.0, "size relative to the object")


@dataclass(frozen=True)
class Scene(_Settings):
    """Everything that decides a trial image besides the mesh itself."""

    FILE: ClassVar[str] = "scene"

    width: int = number(512, 1, 16384, "image width, pixels")
    height: int = number(512, 1, 16384, "image height, pixels")
    samples: int = number(4, 0, 16, "multisample anti-aliasing samples (0: off)")
    view: View = View()
    size: Size = Size()
    position: tuple[float, float] = (0.0, 0.0)
    lighting: Lighting = Lighting()
    material: Material = Material()
    background: Background = Background()
    distractors: Distractors = Distractors()

    def __post_init__(self) -> None:
        super().__post_init__()
        if not all(-1.0 <= p <= 1.0 for p in self.position):
            raise SceneError(f"setting 'position' = {list(self.position)!r}; expected x and y "
                             "in [-1, 1] (image centre is 0, 0)")

    def with_(self, **changes: Any) -> Scene:
        """A copy with some settings replaced."""
        return replace(self, **changes)

def camouflage(scene: Scene, texture: str = "leafy", seed: int = 0, tile: float = 160.0,
               distractors: int = 0) -> Scene:
    """The camouflage version of ``scene`` (the paper's Figure 2B).

    Object and background get the same texture at the same scale, the light is made mostly
    ambient (so shading does not give the object away), and ``distractors`` blobs of the same
    surface may be added. Size, viewpoint and position are kept: choose them to resize,
    re-orient and place the object.
    """
    if texture not in TEXTURES:
        raise SceneError(f"camouflage texture {texture!r}; expected one of "
                         f"{', '.join(TEXTURES)}")
    lighting = Lighting(ambient=0.8, lights=(Light(intensity=0.25),), specular=0.0)
    return replace(
        scene,
        material=Material(kind=texture, seed=seed, tile=tile),
        background=Background(kind=texture, seed=seed, tile=tile),
        lighting=lighting,
        distractors=replace(scene.distractors, count=distractors, seed=seed),
    )
