"""A leaner pyrender off-screen renderer: single-sample framebuffer, colour-only read-back.

pyrender 0.1.45 hard-codes a 4x MSAA framebuffer on EGL and reads the depth buffer back on every
frame; on Mesa llvmpipe (CPU) both cost more than drawing our few merged meshes. This subclass keeps
pyrender's scene, shaders and draw loop and only replaces the framebuffer set-up and read-back
(private methods, hence the version pin checked below). Depth is read only when asked for.

Import this module (or anything under flightsim.render that renders) before any other OpenGL user:
it selects EGL unless PYOPENGL_PLATFORM is already set.
"""

from __future__ import annotations

import logging
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pyrender  # noqa: E402
from OpenGL import GL  # noqa: E402
from pyrender.renderer import Renderer  # noqa: E402

log = logging.getLogger(__name__)

# NumPy 2 removed np.infty, which pyrender uses in Mesh.bounds / Scene.bounds (and so in shadows
# and the viewer). We never ask for bounds, never render shadows and pass explicit camera
# intrinsics, so no shim is installed: tests/test_render.py checks a render works without one.

_TESTED_PYRENDER = "0.1.45"
if getattr(pyrender, "__version__", _TESTED_PYRENDER) != _TESTED_PYRENDER:  # pragma: no cover
    log.warning("pyrender %s: the single-sample framebuffer was written against %s", pyrender.__version__, _TESTED_PYRENDER)


class _SingleSampleRenderer(Renderer):
    """pyrender's Renderer drawing straight into one single-sample framebuffer (no MSAA, no blit)."""

    read_depth: bool = False

    def _configure_main_framebuffer(self) -> None:
        if self._main_fb is not None and self._main_fb_dims != (self.viewport_width, self.viewport_height):
            self._delete_main_framebuffer()
        if self._main_fb is not None:
            return
        cb, db = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, cb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, self.viewport_width, self.viewport_height)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, db)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, self.viewport_width, self.viewport_height)
        fb = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, fb)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, cb)
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, db)
        status = GL.glCheckFramebufferStatus(GL.GL_DRAW_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"off-screen framebuffer incomplete (status 0x{int(status):x})")
        # pyrender draws into _main_fb_ms: point it at the single-sample buffer.
        self._main_fb = self._main_fb_ms = fb
        self._main_cb = self._main_cb_ms = cb
        self._main_db = self._main_db_ms = db
        self._main_fb_dims = (self.viewport_width, self.viewport_height)

    def _delete_main_framebuffer(self) -> None:
        if self._main_fb is not None:
            GL.glDeleteFramebuffers(1, [self._main_fb])
            GL.glDeleteRenderbuffers(2, [self._main_cb, self._main_db])
        self._main_fb = self._main_fb_ms = None
        self._main_cb = self._main_cb_ms = None
        self._main_db = self._main_db_ms = None
        self._main_fb_dims = (None, None)

    def _read_main_framebuffer(self, scene, flags):  # noqa: ANN001 - pyrender's signature
        width, height = self._main_fb_dims
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
        buf = GL.glReadPixels(0, 0, width, height, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
        color = np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 3)[::-1].copy()
        depth = None
        if self.read_depth:
            zbuf = GL.glReadPixels(0, 0, width, height, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
            depth = np.frombuffer(zbuf, dtype=np.float32).reshape(height, width)[::-1]
        return color, depth


def linear_depth(z: np.ndarray, znear: float, zfar: float) -> np.ndarray:
    """Window z (0..1) -> distance along the optical axis in metres; 0 where nothing was drawn."""
    ndc = 2.0 * z.astype(np.float64) - 1.0
    d = 2.0 * znear * zfar / (zfar + znear - ndc * (zfar - znear))
    return np.where(z < 1.0, d, 0.0)


class FastOffscreenRenderer(pyrender.OffscreenRenderer):
    """OffscreenRenderer whose GL renderer is single-sample and reads depth only on request.

    Use ``shared_offscreen()``: one per process, never deleted (see the module note)."""

    def _create(self) -> None:
        super()._create()
        self._renderer.__class__ = _SingleSampleRenderer

    def render_rgb(self, scene: pyrender.Scene, flags: int, *, depth: bool = False,
                   seg_node_map: dict | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Render: (H, W, 3) uint8 colour and, when depth=True, the (H, W) float32 depth buffer as
        stored (window z in 0..1, 1 = nothing drawn; see ``linear_depth``)."""
        self._renderer.read_depth = depth
        try:
            return self.render(scene, flags, seg_node_map=seg_node_map)
        finally:
            self._release()

    def _release(self) -> None:
        """Un-bind the context from this thread (pyrender's EGL make_uncurrent is a no-op).

        render() makes the context current on entry; releasing it afterwards lets the one shared
        context be used from whichever thread renders next (a SITL thread in tests, then the main
        thread), which EGL otherwise refuses with EGL_BAD_ACCESS."""
        platform = getattr(self, "_platform", None)
        display = getattr(platform, "_egl_display", None)
        if display is not None:
            from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglMakeCurrent

            eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)


_SHARED: FastOffscreenRenderer | None = None


def shared_offscreen(width: int, height: int) -> FastOffscreenRenderer:
    """The process's one GL context, resized to ``width`` x ``height``.

    Deleting an EGL renderer terminates the EGL display every other renderer in the process uses,
    so the context is created once and kept for the life of the process; ChaseRenderers share it
    (each with its own scene; pyrender moves meshes in and out of the context as scenes change)."""
    global _SHARED
    if _SHARED is None:
        _SHARED = FastOffscreenRenderer(width, height)
        log.debug("EGL off-screen context created (%s)", GL.glGetString(GL.GL_RENDERER))
    _SHARED.viewport_width, _SHARED.viewport_height = width, height
    return _SHARED


class DynamicMesh:
    """One mesh whose vertices (and colours) are rewritten every frame, drawn in one call.

    Moving objects (cars, the intruder) are posed on the CPU and uploaded as one buffer: a handful
    of kilobytes per frame costs far less than a draw call per object."""

    def __init__(self, positions: np.ndarray, colours: np.ndarray) -> None:
        self.count = len(positions)
        indices = np.arange(self.count, dtype=np.uint32).reshape(-1, 3)
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0], doubleSided=False)
        self.primitive = pyrender.Primitive(positions=positions, color_0=colours, indices=indices, material=material)
        self.mesh = pyrender.Mesh([self.primitive])

    def update(self, positions: np.ndarray, colours: np.ndarray) -> None:
        if len(positions) != self.count:
            raise ValueError(f"dynamic mesh holds {self.count} vertices, got {len(positions)}")
        prim = self.primitive
        if prim._vaid is None:  # not uploaded yet: pyrender will upload these on the next render
            prim.positions = positions
            prim.color_0 = colours
            return
        # Same interleaving pyrender uses for a primitive with positions and colours only.
        data = np.ascontiguousarray(np.hstack([positions, colours]), dtype=np.float32)
        if _SHARED is not None:
            _SHARED._platform.make_current()  # released after each render (see _release)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, prim._buffers[0])
        GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, data.nbytes, data)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)
