"""Both eyes in one offscreen pass: MuJoCo's side-by-side stereo mode, one read-back.

On a software renderer (Mesa llvmpipe through EGL) a frame's cost is mostly fixed per pass and
per read-back, so the two cameras share one framebuffer, one `mjr_render` (stereo side by side:
the left half from one camera, the right half from the other) and one `mjr_readPixels`. The
head's own body (geom group 2) is left out of the eye views: no camera can see it, and drawing it
would double the cost. RGB and depth come from the same pass. No multisampling: it doubles the
cost, and marker centres are found within 0.1 px (median) of their projection without it
(tests/test_model.py). The scene's headlight is ambient only: in stereo mode a directional
headlight would follow the first camera and light both halves (tests/test_render.py checks each
half against MuJoCo's own Renderer for that camera).

Scenery textures (the backdrop wall) are sampled from the nearest mipmap level, bilinearly,
instead of MuJoCo's trilinear blend of two levels: on llvmpipe that blend costs a fifth of a
small frame (84x84 pairs: 0.42 against 0.35 ms), and the wall is only a background. The board
and the target keep trilinear filtering, as detection accuracy depends on them.

llvmpipe rasterises in worker threads by default; for small frames the hand-over costs more
than it saves (84x84 pairs: about 1.4x slower on 2 cores; 640x432: about 10 % faster), so when a
process's first renderer draws small frames it asks Mesa to draw in the calling thread
(LP_NUM_THREADS=0), unless LP_NUM_THREADS is already set. Mesa reads the variable once, at the
first GL context; other drivers ignore it.

With a `margin`, each eye's frame grows by that many pixels on every side and its frustum with
it, at the same pixel scale and principal point: the pinhole frame a distorting lens samples
(`dijit_gym/sim/lens.py`). Without one, nothing changes.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

HEAD_BODY_GROUP = 2
_GL_CAMERA_FIELDS = (  # what mjv_averageCamera fills in and mjr_render reads
    "pos",
    "forward",
    "up",
    "frustum_center",
    "frustum_width",
    "frustum_bottom",
    "frustum_top",
    "frustum_near",
    "frustum_far",
    "orthographic",
)


SCENERY_TEXTURES = ("wall",)  # textures no measurement depends on (see the module docstring)
INLINE_RASTER_MAX_WIDTH = 160  # frames up to this wide (per eye) draw fastest without threads
_FIRST_CONTEXT_MADE = False


def _choose_rasterizer_threads(width: int) -> None:
    """Before the process's first GL context: small frames draw in the calling thread."""
    global _FIRST_CONTEXT_MADE
    if not _FIRST_CONTEXT_MADE and width <= INLINE_RASTER_MAX_WIDTH:
        os.environ.setdefault("LP_NUM_THREADS", "0")
    _FIRST_CONTEXT_MADE = True


def _sample_scenery_from_nearest_mipmap(model: mujoco.MjModel, ctx: mujoco.MjrContext) -> None:
    """Bilinear filtering within the nearest mipmap level for SCENERY_TEXTURES (current context)."""
    from OpenGL import GL

    for name in SCENERY_TEXTURES:
        texture = model.texture(name).id if name in _texture_names(model) else None
        if texture is not None and model.tex_type[texture] == mujoco.mjtTexture.mjTEXTURE_2D:
            GL.glBindTexture(GL.GL_TEXTURE_2D, int(ctx.texture[texture]))
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_NEAREST)
    GL.glBindTexture(GL.GL_TEXTURE_2D, 0)


def _texture_names(model: mujoco.MjModel) -> set[str]:
    return {model.texture(i).name for i in range(model.ntex)}


class BinocularRenderer:
    """Renders two named cameras of `model` at (width, height) each, in one GL context; with
    `margin` (x, y pixels), at (width + 2 x, height + 2 y), the same cameras over a wider field."""

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        cameras: tuple[str, str],
        margin: tuple[int, int] = (0, 0),
    ):
        from mujoco import gl_context

        if len(cameras) != 2:
            raise ValueError(f"BinocularRenderer renders exactly two cameras, got {cameras!r}")
        mx, my = (int(m) for m in margin)
        if mx < 0 or my < 0:
            raise ValueError(f"margin must be two non-negative pixel counts, got {margin!r}")
        self._model = model
        self.margin = (mx, my)
        # The frustum grows by these fractions of its span on each side (the pixel scale stays).
        self._grow = (mx / int(width), my / int(height))
        self.width, self.height = int(width) + 2 * mx, int(height) + 2 * my
        self.cameras = tuple(cameras)
        saved_samples = model.vis.quality.offsamples
        saved_size = (model.vis.global_.offwidth, model.vis.global_.offheight)
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = 2 * self.width  # exactly the two halves: on a software
        model.vis.global_.offheight = self.height  # renderer every buffer pixel costs
        _choose_rasterizer_threads(self.width)
        try:
            self._gl = gl_context.GLContext(model.vis.global_.offwidth, model.vis.global_.offheight)
            self._gl.make_current()
            self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        finally:
            model.vis.quality.offsamples = saved_samples
            model.vis.global_.offwidth, model.vis.global_.offheight = saved_size
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        _sample_scenery_from_nearest_mipmap(model, self._ctx)
        self._scene = mujoco.MjvScene(model, maxgeom=200)
        self._second_eye = mujoco.MjvScene(model, maxgeom=1)  # only its cameras are used
        self._option = mujoco.MjvOption()
        self._option.geomgroup[HEAD_BODY_GROUP] = 0
        self._perturb = mujoco.MjvPerturb()
        self._cams = []
        for name in self.cameras:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = model.camera(name).id
            self._cams.append(cam)
        self._full = mujoco.MjrRect(0, 0, 2 * self.width, self.height)
        self._rgb = np.empty((self.height, 2 * self.width, 3), np.uint8)
        self._depth = np.empty((self.height, 2 * self.width), np.float32)
        extent = model.stat.extent
        self._near, self._far = model.vis.map.znear * extent, model.vis.map.zfar * extent

    def render(self, data: mujoco.MjData, depth: bool = False) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
        """{camera: (rgb HxWx3 uint8, depth HxW float32 metres or None)}, fresh arrays."""
        self._gl.make_current()
        scene = self._scene
        mujoco.mjv_updateScene(
            self._model, data, self._option, self._perturb, self._cams[0], mujoco.mjtCatBit.mjCAT_ALL, scene
        )
        mujoco.mjv_updateCamera(self._model, data, self._cams[1], self._second_eye)
        # A fixed camera's two GL cameras sit +/- ipd/2 apart; the camera itself is their mean.
        eyes = (mujoco.mjv_averageCamera(*scene.camera), mujoco.mjv_averageCamera(*self._second_eye.camera))
        for gl_camera, eye in zip(scene.camera, eyes):
            for field in _GL_CAMERA_FIELDS:
                setattr(gl_camera, field, getattr(eye, field))
            if self.margin != (0, 0):
                _widen(gl_camera, *self._grow)
        scene.stereo = mujoco.mjtStereo.mjSTEREO_SIDEBYSIDE
        mujoco.mjr_render(self._full, scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth if depth else None, self._full, self._ctx)
        rgb = self._rgb[::-1]
        metres = None
        if depth:
            # This context keeps OpenGL's standard depth range (tests/test_render.py checks it against
            # mujoco.Renderer): window depth z maps to near * far / (far - z (far - near)).
            # float32 is enough: 3e-4 relative error at the far plane, far less up close.
            z = self._depth[::-1]
            metres = np.float32(self._near * self._far) / (
                np.float32(self._far) - z * np.float32(self._far - self._near)
            )
        out = {}
        for i, name in enumerate(self.cameras):
            cols = slice(i * self.width, (i + 1) * self.width)
            out[name] = (
                np.ascontiguousarray(rgb[:, cols]),
                None if metres is None else np.ascontiguousarray(metres[:, cols]),
            )
        return out

    def close(self) -> None:
        if getattr(self, "_ctx", None) is not None:
            self._gl.make_current()
            self._ctx.free()
            self._ctx = None
            self._gl.free()


def _widen(gl_camera: mujoco.MjvGLCamera, grow_x: float, grow_y: float) -> None:
    """Extend a GL camera's frustum by these fractions of its width and height on each side
    (horizontal centre kept; left and right follow from the viewport's aspect in mjr_render)."""
    span = gl_camera.frustum_top - gl_camera.frustum_bottom
    gl_camera.frustum_bottom -= grow_y * span
    gl_camera.frustum_top += grow_y * span
    gl_camera.frustum_width *= 1 + 2 * grow_x
