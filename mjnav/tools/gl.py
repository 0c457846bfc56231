"""Offscreen OpenGL for the episode renderer: the backend, and ``mujoco.Renderer``.

``mujoco.Renderer`` creates the GL context, the MuJoCo render context, the scene
and reads the pixels back. It has no method for the two other things mjnav needs,
so :func:`upload_hfield` and :func:`render_with_caption` use its GL and render
contexts (``_gl_context``, ``_mjr_context``): mujoco 4.0.1 has no public way to
re-upload an asset (requested in mujoco issue #1410) or to draw 2D text between
``mjr_render`` and the read-back. They are kept here, in one place, so a mujoco
release that renames them breaks this module only.

mujoco reads ``MUJOCO_GL`` once, when it is first imported, and
``mujoco.Renderer`` uses the backend chosen then; :func:`gl_backend` checks
``MUJOCO_GL`` again when a renderer is opened, to explain a backend that cannot
work. The ``mjnav`` CLI sets ``MUJOCO_GL=egl`` before anything imports mujoco.
"""

from __future__ import annotations

import os
import warnings

import mujoco
import numpy as np

from mjnav.errors import MjnavError

EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgles2"
"""Debian packages that give headless EGL through Mesa (FACTS.md, Rendering)."""
OFFSCREEN_BACKENDS = ("egl", "osmesa", "glfw")
"""``MUJOCO_GL`` values that can render offscreen (glfw needs a display)."""

_BACKEND_MODULES = {"mujoco.egl": "egl", "mujoco.osmesa": "osmesa", "mujoco.glfw": "glfw"}


def gl_backend() -> str:
    """The GL backend a renderer opened now would use; MjnavError if it cannot render offscreen.

    ``MUJOCO_GL`` is read now; it must name the backend mujoco loaded when it was
    imported, because that is the one ``mujoco.Renderer`` uses. Unset, mujoco uses glfw.
    """
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if requested and requested not in OFFSCREEN_BACKENDS:
        raise MjnavError(f"MUJOCO_GL={requested!r} cannot render offscreen; use MUJOCO_GL=egl "
                         "(or osmesa, or glfw with a display)")
    context_class = getattr(mujoco, "GLContext", None)
    if context_class is None:  # mujoco was imported with MUJOCO_GL=disable (or off, 0, ...)
        raise MjnavError("mujoco was imported with rendering disabled; set MUJOCO_GL=egl before "
                         "mujoco is imported")
    # A backend whose import failed leaves a placeholder class from another module: None here.
    loaded = _BACKEND_MODULES.get(getattr(context_class, "__module__", ""))
    if requested and loaded and requested != loaded:
        raise MjnavError(f"MUJOCO_GL={requested} was set after mujoco was imported with the {loaded} "
                         "backend; set MUJOCO_GL before mujoco is imported")
    return requested or loaded or "glfw"


def open_renderer(model, width: int, height: int, max_geom: int) -> tuple[str, mujoco.Renderer]:
    """``(backend, renderer)``: a ``mujoco.Renderer`` of ``width`` x ``height`` pixels with
    room for ``max_geom`` geoms and a caption font sized for ``height``.

    Raises a one-line MjnavError when no offscreen GL backend works; for EGL it names
    the packages to install. The caller checks the size against the offscreen buffer.
    """
    backend = gl_backend()
    try:
        with warnings.catch_warnings(record=True) as caught:  # glfw warns before it fails (no DISPLAY)
            warnings.simplefilter("always")
            renderer = mujoco.Renderer(model, height, width, max_geom=max_geom, font_scale=_font_scale(height))
    except Exception as e:  # the GL stack reports missing drivers in many ways
        raise MjnavError(_backend_message(backend, e)) from e
    for w in caught:  # it worked: the warnings are worth seeing after all
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return backend, renderer


def upload_hfield(renderer: mujoco.Renderer, hfield_id: int) -> None:
    """Copy heightfield ``hfield_id`` of the renderer's model to its GL context again."""
    renderer._gl_context.make_current()
    mujoco.mjr_uploadHField(renderer.model, renderer._mjr_context, hfield_id)


def render_with_caption(renderer: mujoco.Renderer, caption: tuple[str, str], out: np.ndarray) -> np.ndarray:
    """Render the renderer's scene with ``caption`` (labels, values) in the top-left
    corner, into ``out`` (``(height, width, 3)`` uint8); returns a new top-down image."""
    # The calls of Renderer.render() with mjr_overlay in between, where it has no hook.
    renderer._gl_context.make_current()
    context = renderer._mjr_context
    rect = mujoco.MjrRect(0, 0, renderer.width, renderer.height)
    mujoco.mjr_render(rect, renderer.scene, context)
    mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, rect,
                       caption[0], caption[1], context)
    mujoco.mjr_readPixels(out, None, rect, context)
    return out[::-1].copy()  # GL rows run bottom-up


def _backend_message(backend: str, error: BaseException) -> str:
    reason = " ".join(str(error).split()) or type(error).__name__
    if backend == "egl":
        return (f"headless rendering through EGL is not available ({reason}); "
                f"install the Mesa EGL packages: apt-get install {EGL_PACKAGES} "
                "(or, on an NVIDIA machine, the driver's libEGL)")
    if backend == "osmesa":
        return f"OSMesa rendering is not available ({reason}); install libosmesa6, or use MUJOCO_GL=egl"
    return (f"MUJOCO_GL={backend} rendering is not available ({reason}); on a headless machine "
            "set MUJOCO_GL=egl before mujoco is imported")


def _font_scale(height: int) -> mujoco.mjtFontScale:
    if height <= 160:
        return mujoco.mjtFontScale.mjFONTSCALE_50
    if height <= 300:
        return mujoco.mjtFontScale.mjFONTSCALE_100
    if height <= 600:
        return mujoco.mjtFontScale.mjFONTSCALE_150
    return mujoco.mjtFontScale.mjFONTSCALE_200
