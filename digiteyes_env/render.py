"""Headless grey-image rendering of a hand state through one or more cameras (MuJoCo)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from digiteyes_env.mjcf import hand_mjcf, mujoco_joint_names
from tracker import Camera, HandModel, checks

# EGL is the headless default; a user's own choice (osmesa, glfw) is respected.
os.environ.setdefault("MUJOCO_GL", "egl")

GL_HELP = (
    "MuJoCo could not create an OpenGL context with MUJOCO_GL={backend!r}. Headless rendering "
    "needs EGL (Debian/Ubuntu: `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`) or "
    "OSMesa (`apt-get install libosmesa6` and MUJOCO_GL=osmesa); with a display, MUJOCO_GL=glfw."
)

try:  # MuJoCo binds its GL backend at import (after the MUJOCO_GL default): a bad one fails here
    import mujoco
except (ImportError, RuntimeError, AttributeError, OSError) as _err:
    raise RuntimeError(GL_HELP.format(backend=os.environ.get("MUJOCO_GL"))) from _err

_NOISE_BANK_FRAMES = 8
"""Sensor noise is drawn once per renderer into a bank this many frames long and read at a
random offset each frame: Gaussian per pixel, seeded, and ~50× cheaper than fresh draws."""


class HandRenderer:
    """Renders grey uint8 images of a `HandModel` seen by `cameras`, headless.

    The GL context is created on the first `render` call, so building a renderer (and a rig)
    costs nothing for code that only needs the model and cameras.
    """

    def __init__(
        self,
        model: HandModel,
        cameras: Sequence[Camera],
        *,
        noise_sigma: float = 0.0,
        seed: int | None = None,
        marker_radius: float | None = None,
    ) -> None:
        noise_sigma = checks.number("noise_sigma", noise_sigma, minimum=0, unit="grey levels")
        seed = checks.seed("seed", seed)
        if not isinstance(model, HandModel):
            raise ValueError(f"model must be a tracker.HandModel, got {type(model).__name__}")
        if isinstance(cameras, Camera):
            cameras = [cameras]
        if not isinstance(cameras, list | tuple) or not cameras or not all(isinstance(c, Camera) for c in cameras):
            raise ValueError(f"cameras must be a non-empty list of tracker.Camera, got {cameras!r:.80}")
        names = [c.name for c in cameras]
        if len(set(names)) != len(names):  # MuJoCo finds each by its name
            raise ValueError(f"camera names must be distinct, got {names}")
        sizes = {(c.width, c.height) for c in cameras}
        if len(sizes) != 1:
            raise ValueError(f"all cameras of a renderer must share one image size, got {sorted(sizes)}")
        self.model = model
        self.cameras = list(cameras)
        self.width, self.height = sizes.pop()
        self.noise_sigma = float(noise_sigma)
        self.rng = np.random.default_rng(seed)
        self.xml = hand_mjcf(model, self.cameras, marker_radius=marker_radius)
        self.mj_model = mujoco.MjModel.from_xml_string(self.xml)
        self.mj_data = mujoco.MjData(self.mj_model)
        qpos_adr = []
        for name in mujoco_joint_names(model):
            adr = self.mj_model.jnt_qposadr[mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)]
            qpos_adr += list(range(adr, adr + (7 if name == "palm_free" else 1)))
        self._qpos_adr = np.array(qpos_adr)
        self._gl: mujoco.Renderer | None = None
        self._noise: np.ndarray | None = None

    def reseed(self, seed: int | None) -> None:
        """Restart the sensor noise from `seed` (the same seed gives the same noisy images)."""
        self.rng = np.random.default_rng(checks.seed("seed", seed))
        self._noise = None

    # ------------------------------------------------------------------ state
    def set_state(self, q: np.ndarray) -> None:
        """Pose the MuJoCo hand at state q (clipped to the model's limits, see HandModel.clip)."""
        q = self.model.clip(q)
        if self.model.palm == "free":
            q = np.concatenate([q[4:7], q[0:4], q[7:]])  # MuJoCo's free joint: position, then quaternion
        self.mj_data.qpos[self._qpos_adr] = q
        mujoco.mj_kinematics(self.mj_model, self.mj_data)
        mujoco.mj_camlight(self.mj_model, self.mj_data)  # camera and light poses live here

    def set_state_unclipped(self, q: np.ndarray) -> None:
        """Pose the MuJoCo hand at state q as given, beyond the model's limits too (a hand
        slid out of the tracked workspace, e.g. out of view); ValueError for malformed q."""
        q = self.model.check_state(q)
        if self.model.palm == "free":
            q = np.concatenate([q[4:7], q[0:4] / np.linalg.norm(q[0:4]), q[7:]])
        self.mj_data.qpos[self._qpos_adr] = q
        mujoco.mj_kinematics(self.mj_model, self.mj_data)
        mujoco.mj_camlight(self.mj_model, self.mj_data)

    def render_unclipped(self, q: np.ndarray) -> list[np.ndarray]:
        """`render` of a state beyond the limits (see `set_state_unclipped`)."""
        self.set_state_unclipped(q)
        return self.render_current()

    def site_position(self, name: str) -> np.ndarray:
        """World position (3,) of a named MJCF site at the last `set_state`."""
        return self.mj_data.site(name).xpos.copy()

    # ------------------------------------------------------------------ images
    def _context(self) -> mujoco.Renderer:
        if self._gl is None:
            try:
                self._gl = mujoco.Renderer(self.mj_model, height=self.height, width=self.width)
            except Exception as err:  # mujoco raises several types for a missing GL
                if "framebuffer" in str(err):  # a working GL that cannot hold an image this large
                    raise ValueError(f"image size {self.width}x{self.height} is larger than OpenGL "
                                     f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}) renders offscreen here: "
                                     "render smaller images") from err
                raise RuntimeError(GL_HELP.format(backend=os.environ.get("MUJOCO_GL"))) from err
        return self._gl

    def render(self, q: np.ndarray) -> list[np.ndarray]:
        """One grey uint8 image (height, width) per camera of the hand at state q."""
        self.set_state(q)
        return self.render_current()

    def render_current(self) -> list[np.ndarray]:
        """Grey images of the scene as it stands (after `set_state` or a mocap move)."""
        gl = self._context()
        images = []
        for cam in self.cameras:
            gl.update_scene(self.mj_data, camera=cam.name)
            rgb = gl.render()
            # Every material is grey, so one channel is the grey image.
            images.append(self._add_noise(np.ascontiguousarray(rgb[:, :, 0])))
        return images

    def _add_noise(self, image: np.ndarray) -> np.ndarray:
        if self.noise_sigma == 0:
            return image
        size = image.size
        if self._noise is None:
            bank = self.rng.normal(0.0, self.noise_sigma, size=_NOISE_BANK_FRAMES * size)
            self._noise = bank.astype(np.float32)
        start = int(self.rng.integers(0, len(self._noise) - size))
        noisy = image.astype(np.float32) + self._noise[start : start + size].reshape(image.shape)
        np.rint(noisy, out=noisy)
        return np.clip(noisy, 0, 255, out=noisy).astype(np.uint8)

    def close(self) -> None:
        if self._gl is not None:
            self._gl.close()
            self._gl = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the GL library may be gone already
            pass
