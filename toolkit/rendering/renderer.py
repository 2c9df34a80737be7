"""The renderer: a mesh and a :class:`~toolkit.rendering.scene.Scene` in, an image out.

Each image is drawn in two passes into a multisampled framebuffer with two colour targets
(the picture and the object mask): the background (colour, tiled texture or covering image),
then the object and any distractors with depth test and back-face culling. The framebuffer
is resolved (multisampled buffers read directly give black) and read back, rows flipped to
top-down. Lighting is computed in linear light and encoded to sRGB in the shader; textures
are decoded from sRGB before upload, so filtering and shading happen on linear values.
"""

from __future__ import annotations

import hashlib
import threading
import weakref
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.errors import InputError
from toolkit.mesh import Mesh, icosahedron
from toolkit.rendering import textures
from toolkit.rendering.camera import (
    Placement,
    normalised,
    place,
    place_scaled,
    projected_extent,
    unit_radius,
)
from toolkit.rendering.context import RenderError, gl_context, park
from toolkit.rendering.scene import Background, Material, Scene, View

TEXTURE_SIZE = 512
"""Side of the generated procedural textures, texels (they tile seamlessly)."""


@dataclass(frozen=True)
class Rendering:
    """One rendered image.

    Attributes
    ----------
    image : (h, w, 4) uint8
        RGBA, top row first. Alpha is 255 except with a transparent background.
    coverage : (h, w) uint8
        How much of each pixel the object covers (255: fully), distractors excluded.
    """

    image: np.ndarray
    coverage: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(h, w) bool: pixels at least half covered by the object."""
        return self.coverage >= 128

    def png(self, compress_level: int = 1) -> bytes:
        """The image as PNG bytes (deterministic: no time stamps)."""
        return _png(self.image, compress_level)

    def mask_png(self, compress_level: int = 1) -> bytes:
        """The coverage as a greyscale PNG."""
        return _png(self.coverage, compress_level)

    def save(self, path: str | Path, mask_path: str | Path | None = None,
             compress_level: int = 1) -> str:
        """Write the PNG (and the mask PNG) atomically; returns the image's sha256."""
        from toolkit.io import write_bytes

        data = self.png(compress_level)
        write_bytes(path, data)
        if mask_path is not None:
            write_bytes(mask_path, self.mask_png(compress_level))
        return hashlib.sha256(data).hexdigest()


def _png(array: np.ndarray, compress_level: int) -> bytes:
    """PNG bytes of an (h, w, 4) RGBA or (h, w) greyscale uint8 array."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG", compress_level=compress_level)
    return buffer.getvalue()


def _shader(name: str) -> str:
    return (resources.files("toolkit.rendering") / "shaders" / name).read_text(encoding="utf-8")


def _linear(color: tuple[int, int, int]) -> tuple[float, ...]:
    return tuple(float(c) for c in textures.srgb_to_linear(np.asarray(color) / 255.0))


class Renderer:
    """Renders meshes into images; keeps its GL resources between images.

    Use one renderer per thread (it draws with that thread's context), and release it when
    done (or use it as a context manager).
    """

    def __init__(self) -> None:
        self.ctx = gl_context()
        self._object = self.ctx.program(vertex_shader=_shader("object.vert"),
                                        fragment_shader=_shader("object.frag"))
        self._backdrop = self.ctx.program(vertex_shader=_shader("background.vert"),
                                          fragment_shader=_shader("background.frag"))
        self._empty_vao = self.ctx.vertex_array(self._backdrop, [])
        self._targets: dict[tuple[int, int, int], tuple[Any, Any]] = {}
        self._textures: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
        self._mesh_buffers: tuple[Any, Any, Any, Any] | None = None

    # -- resources ---------------------------------------------------------------------------

    def release(self) -> None:
        """Free every GL object this renderer made."""
        park()
        for pair in self._targets.values():
            _release_framebuffers(pair)
        self._targets.clear()
        for tex in self._textures.values():
            tex.release()
        self._textures.clear()
        self._drop_mesh()
        self._empty_vao.release()
        self._object.release()
        self._backdrop.release()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    def _framebuffers(self, width: int, height: int, samples: int) -> tuple[Any, Any]:
        """The (drawn, resolved) framebuffers for this size, made if needed, and bound."""
        key = (width, height, samples)
        if key not in self._targets:
            if samples > self.ctx.max_samples:
                raise InputError(f"setting 'samples' = {samples}; this OpenGL supports at most "
                                 f"{self.ctx.max_samples}")
            size = (width, height)
            resolved = self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer(size, 4),
                                   self.ctx.renderbuffer(size, 1)],
                depth_attachment=self.ctx.depth_renderbuffer(size))
            drawn = resolved if samples == 0 else self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer(size, 4, samples=samples),
                                   self.ctx.renderbuffer(size, 1, samples=samples)],
                depth_attachment=self.ctx.depth_renderbuffer(size, samples=samples))
            # Bind the new ones before freeing the old: deleting a bound framebuffer is an
            # error. Trial images rarely change size, so one size is kept.
            drawn.use()
            for old in list(self._targets):
                _release_framebuffers(self._targets.pop(old))
            self._targets[key] = (drawn, resolved)
        drawn, resolved = self._targets[key]
        drawn.use()
        return drawn, resolved

    def _texture(self, kind: str, seed: int, image: str) -> Any:
        if kind == "image":
            path = Path(image)
            stamp = path.stat().st_mtime_ns if path.is_file() else -1
            key: tuple[Any, ...] = ("image", str(path.resolve()), stamp)
        else:
            key = (kind, seed)
        if key in self._textures:
            self._textures.move_to_end(key)
            return self._textures[key]
        if kind == "image":
            pixels = textures.load_image(image)
        else:
            pixels = textures.procedural(kind, TEXTURE_SIZE, rng=seed)
        linear = textures.srgb_to_linear(textures.to_float(pixels)).astype("f4")
        height, width = linear.shape[:2]
        if max(width, height) > self.ctx.info["GL_MAX_TEXTURE_SIZE"]:
            raise InputError(f"{image}: image of {width}x{height} is larger than this OpenGL's "
                             f"largest texture ({self.ctx.info['GL_MAX_TEXTURE_SIZE']})")
        # GL's first texture row is the bottom one.
        tex = self.ctx.texture((width, height), 3, np.ascontiguousarray(linear[::-1]).tobytes(),
                               dtype="f4")
        tex.build_mipmaps()
        import moderngl

        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self._textures[key] = tex
        while len(self._textures) > 16:
            self._textures.popitem(last=False)[1].release()
        return tex

    def _drop_mesh(self) -> None:
        if self._mesh_buffers is not None:
            for obj in self._mesh_buffers[1:]:
                obj.release()
            self._mesh_buffers = None

    def _mesh_vao(self, mesh: Mesh, unit: np.ndarray) -> Any:
        """Vertex array of ``mesh``; the last one is kept, since a mesh is often drawn again."""
        if self._mesh_buffers is not None and self._mesh_buffers[0]() is mesh:
            return self._mesh_buffers[3]
        self._drop_mesh()
        normals = Mesh(unit, mesh.faces).vertex_normals
        data = np.hstack([unit, normals]).astype("f4")
        vbo = self.ctx.buffer(data.tobytes())
        ibo = self.ctx.buffer(mesh.faces.astype("i4").tobytes())
        vao = self.ctx.vertex_array(self._object, [(vbo, "3f 3f", "in_position", "in_normal")],
                                    index_buffer=ibo, index_element_size=4)
        self._mesh_buffers = (weakref.ref(mesh), vbo, ibo, vao)
        return vao

    # -- drawing -----------------------------------------------------------------------------

    def render(self, mesh: Mesh, scene: Scene | None = None,
               distractors: Sequence[Mesh] | None = None) -> Rendering:
        """Render ``mesh`` as ``scene`` describes.

        Parameters
        ----------
        mesh : Mesh
            The object; any units and position (it is centred and sized by the scene).
        scene : Scene, optional
            Defaults to :class:`Scene` ().
        distractors : sequence of Mesh, optional
            Shapes for the scene's distractor objects (default: smooth random blobs).

        Returns
        -------
        Rendering
        """
        scene = scene or Scene()
        w, h = scene.width, scene.height
        _drain_errors(self.ctx)  # report only what this image causes
        unit = normalised(mesh)
        scale = scene.size.scale_in_pixels()
        if scale is None:
            size_px = scene.size.in_pixels(w, h)
            if size_px < 1.0:
                raise InputError(f"object size {size_px:.2f} px; expected at least 1 pixel")
            placement = place(unit, scene.view, size_px, scene.position, w, h)
        else:
            placement = place_scaled(unit, scene.view, scale * unit_radius(mesh),
                                     scene.position, w, h)
            size_px = projected_extent(unit, placement, w, h)
        drawn, resolved = self._framebuffers(w, h, scene.samples)
        ctx = self.ctx
        transparent = scene.background.kind == "transparent"
        drawn.clear(0.0, 0.0, 0.0, 0.0 if transparent else 1.0, depth=1.0)
        import moderngl

        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE | moderngl.BLEND)
        if not transparent:
            self._draw_background(scene.background, w, h)
        ctx.enable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self._set_lighting(scene)
        for shape, where in self._distractor_placements(scene, size_px, distractors):
            self._draw_object(shape, normalised(shape), where, scene.material, mask=0.0)
        self._draw_object(mesh, unit, placement, scene.material, mask=1.0)
        if drawn is not resolved:
            ctx.copy_framebuffer(resolved, drawn)
        error = ctx.error
        if error != "GL_NO_ERROR":
            raise RenderError(f"OpenGL error while rendering: {error}")
        rgba = np.frombuffer(resolved.read(components=4, attachment=0), np.uint8)
        cover = np.frombuffer(resolved.read(components=1, attachment=1, alignment=1), np.uint8)
        image = rgba.reshape(h, w, 4)[::-1].copy()
        coverage = cover.reshape(h, w)[::-1].copy()
        if transparent:
            image = _unpremultiply(image)
        return Rendering(image, coverage)

    def _draw_background(self, bg: Background, width: int, height: int) -> None:
        prog = self._backdrop
        prog["viewport"].value = (float(width), float(height))
        prog["color"].value = _linear(bg.color)
        if bg.kind == "solid":
            prog["mode"].value = 0
        else:
            tex = self._texture(bg.kind, bg.seed, bg.image)
            # A covering image stops at its edges; a texture tiles the picture.
            tex.repeat_x = tex.repeat_y = bg.kind != "image"
            tex.use(0)
            prog["backdrop"].value = 0
            if bg.kind == "image":
                prog["mode"].value = 2
                tw, th = tex.size
                # Cover the picture: show the central part of the image with its aspect kept.
                scale = max(width / tw, height / th)
                prog["cover"].value = (width / (tw * scale), height / (th * scale))
            else:
                prog["mode"].value = 1
                prog["tile"].value = float(bg.tile)
        self._empty_vao.render(vertices=3)

    def _set_lighting(self, scene: Scene) -> None:
        prog, light = self._object, scene.lighting
        prog["ambient"].value = light.ambient
        prog["specular"].value = light.specular
        prog["shininess"].value = light.shininess
        prog["n_lights"].value = len(light.lights)
        directions = np.zeros((8, 3), "f4")
        colors = np.zeros((8, 3), "f4")
        for i, lamp in enumerate(light.lights):
            d = np.asarray(lamp.direction, dtype=float)
            directions[i] = d / np.linalg.norm(d)
            colors[i] = np.asarray(_linear(lamp.color)) * lamp.intensity
        prog["light_direction"].write(directions.tobytes())
        prog["light_color"].write(colors.tobytes())

    def _draw_object(self, mesh: Mesh, unit: np.ndarray, where: Placement,
                     material: Material, mask: float) -> None:
        prog = self._object
        prog["mvp"].write(where.mvp.T.astype("f4").tobytes())
        prog["model_view"].write(where.model_view.T.astype("f4").tobytes())
        prog["normal_view"].write(where.normal_view.T.astype("f4").tobytes())
        prog["mask_value"].value = mask
        prog["albedo"].value = _linear(material.color)
        textured = material.kind != "solid"
        prog["textured"].value = textured
        if textured:
            tex = self._texture(material.kind, material.seed, material.image)
            tex.repeat_x = tex.repeat_y = True  # on an object every texture tiles
            tex.use(1)
            prog["albedo_map"].value = 1
            prog["repeats"].value = where.pixels_per_unit / material.tile
        self._mesh_vao(mesh, unit).render()

    def _distractor_placements(self, scene: Scene, size_px: float,
                               shapes: Sequence[Mesh] | None
                               ) -> list[tuple[Mesh, Placement]]:
        spec = scene.distractors
        if spec.count == 0:
            return []
        rng = np.random.default_rng(spec.seed)
        out = []
        for i in range(spec.count):
            shape = shapes[i % len(shapes)] if shapes else blob(rng)
            view = View(azimuth=float(rng.uniform(-180, 180)),
                        elevation=float(rng.uniform(-60, 60)),
                        roll=float(rng.uniform(-180, 180)),
                        distance=scene.view.distance, fov=scene.view.fov)
            px = size_px * spec.size * float(rng.uniform(0.7, 1.3))
            position = (float(rng.uniform(-0.85, 0.85)), float(rng.uniform(-0.85, 0.85)))
            out.append((shape, place(normalised(shape), view, px, position, scene.width,
                                     scene.height)))
        return out


def _drain_errors(ctx: Any) -> None:
    """Clear OpenGL's error flags (there may be several queued)."""
    for _ in range(16):
        if ctx.error == "GL_NO_ERROR":
            return


def _release_framebuffers(pair: tuple[Any, Any]) -> None:
    """Release a (drawn, resolved) pair and their attachments (each object once)."""
    seen: set[int] = set()
    for fbo in pair:
        if id(fbo) in seen:
            continue
        seen.add(id(fbo))
        for attachment in (*fbo.color_attachments, fbo.depth_attachment):
            if attachment is not None:
                attachment.release()
        fbo.release()


def _unpremultiply(image: np.ndarray) -> np.ndarray:
    """Colours of edge pixels were averaged with transparent black; divide the alpha out."""
    alpha = image[..., 3:4].astype(np.float64)
    rgb = np.where(alpha > 0, image[..., :3] * 255.0 / np.maximum(alpha, 1.0), 0.0)
    return np.concatenate([np.clip(np.round(rgb), 0, 255), alpha], axis=2).astype(np.uint8)


def blob(rng: np.random.Generator, subdivisions: int = 3) -> Mesh:
    """A smooth random blob (a sphere with a few low-frequency bulges): a distractor shape."""
    sphere = icosahedron()
    vertices, faces = np.array(sphere.vertices), np.array(sphere.faces)
    for _ in range(subdivisions):
        vertices, faces = _subdivide(vertices, faces)
    directions = rng.normal(size=(5, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    heights = rng.uniform(0.1, 0.35, size=5)
    bulge = np.zeros(len(vertices))
    for hgt, d in zip(heights, directions, strict=True):
        bulge += hgt * np.exp(4.0 * (vertices @ d - 1.0))
    return Mesh(vertices * (1.0 + bulge)[:, None], faces)


def _subdivide(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle in four and push new vertices onto the unit sphere."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = vertices[unique].mean(axis=1)
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    m = len(vertices) + inverse.reshape(-1, 3)
    a, b, c = faces.T
    ab, bc, ca = m.T
    new_faces = np.concatenate([np.stack(x, axis=1) for x in
                                ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return np.concatenate([vertices, mid]), new_faces


_local = threading.local()


def render(mesh: Mesh, scene: Scene | None = None,
           distractors: Sequence[Mesh] | None = None) -> Rendering:
    """Render with this thread's shared :class:`Renderer` (made on first use)."""
    renderer = getattr(_local, "renderer", None)
    if renderer is None or renderer.ctx is not gl_context():
        renderer = _local.renderer = Renderer()
    return renderer.render(mesh, scene, distractors)
