"""OpenGL contexts: one per thread, made in that thread, headless.

A context is made with EGL (no display needed: llvmpipe on a machine without a GPU, the GPU
where there is one). Contexts must not cross threads (a context used from another thread
renders black), and a process that made one must not fork (use spawn), so each thread asks
:func:`gl_context` for its own.
"""

from __future__ import annotations

import threading
from typing import Any

from toolkit.errors import ToolkitError


class RenderError(ToolkitError):
    """OpenGL is not available, or reported an error."""


_local = threading.local()


def gl_context() -> Any:
    """This thread's moderngl context, made on first use (EGL, else the default backend)."""
    ctx = getattr(_local, "ctx", None)
    if ctx is None:
        import moderngl

        try:
            # moderngl's stub types `backend` as a dict; it is the backend's name.
            ctx = moderngl.create_standalone_context(backend="egl")  # type: ignore[arg-type]
        except Exception as egl_error:  # any failure means: try the next backend
            try:
                ctx = moderngl.create_standalone_context()
            except Exception as exc:
                raise RenderError(f"cannot create an OpenGL 3.3 context (EGL: {egl_error}; "
                                  f"default: {exc}); install libegl1 and libgl1-mesa-dri"
                                  ) from None
        _local.ctx = ctx
    return ctx


def park() -> None:
    """Bind this thread's 1x1 parking framebuffer.

    moderngl restores the previous binding after making a framebuffer; if that one has been
    deleted, the restore is a GL error. So before a renderer deletes its framebuffers it parks
    the context on this one, which lives as long as the context.
    """
    parking = getattr(_local, "parking", None)
    if parking is None:
        ctx = gl_context()
        parking = _local.parking = ctx.framebuffer(color_attachments=[ctx.renderbuffer((1, 1))])
    parking.use()


def release_context() -> None:
    """Release this thread's context and everything made in it."""
    ctx = getattr(_local, "ctx", None)
    if ctx is not None:
        ctx.release()
        _local.ctx = None
        _local.parking = None


def describe() -> dict[str, str]:
    """Vendor, renderer and version of this thread's OpenGL (for provenance)."""
    info = gl_context().info
    return {k: str(info[k]) for k in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION")}
