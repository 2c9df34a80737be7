"""Rendering trial images with moderngl (headless EGL: llvmpipe without a GPU).

Modules
-------
scene
    :class:`~toolkit.rendering.scene.Scene` and its parts: view, size (an extent in pixels or
    degrees, or a world scale), lighting, material, background, distractors;
    :func:`~toolkit.rendering.scene.camouflage`.
camera
    View and projection matrices; exact sizing and placement of an object in the image.
textures
    Tileable procedural textures (noise, marble, leafy), image loading, sRGB conversion.
renderer
    :class:`~toolkit.rendering.renderer.Renderer` and :func:`~toolkit.rendering.renderer.render`:
    a mesh and a scene in, a :class:`~toolkit.rendering.renderer.Rendering` (RGBA image and
    object mask) out.
context
    One OpenGL context per thread.
shaders
    The GLSL programs.

Only :mod:`~toolkit.rendering.context` and :mod:`~toolkit.rendering.renderer` import moderngl,
and only when used.
"""
