"""Camera models of the paper (eq. 4–6): intrinsics C, orthographic and perspective projection.

The pipeline in small steps: world -> camera (`cam_from_world`) -> ideal projection P̄ ->
pixels (C). Camera frame: x right, y down, z forward (the viewing direction), so a visible
point has Z > 0. Pixel (u, v): u to the right, v down, integer values at pixel centres
(OpenCV's convention, which `cv2.remap` samples with).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from tracker import checks

PROJECTIONS = ("perspective", "orthographic")


@dataclass(frozen=True)
class Camera:
    """A calibrated camera: intrinsics, pose and projection model."""

    name: str
    """Camera name (the MJCF camera is named the same)."""
    width: int
    """Image width (pixels)."""
    height: int
    """Image height (pixels)."""
    alpha_u: float
    """Horizontal scale: pixels per unit of X/Z (perspective) or per metre (orthographic)."""
    alpha_v: float
    """Vertical scale, as alpha_u."""
    u0: float
    """Principal point u (pixels)."""
    v0: float
    """Principal point v (pixels)."""
    cam_from_world: np.ndarray = field(repr=False)
    """Rigid transform (4, 4) taking world points into the camera frame."""
    projection: str = "perspective"
    """"perspective" (P̄ = [X/Z, Y/Z, 1]) or "orthographic" (P̄ = [X, Y, 1])."""

    def __post_init__(self) -> None:
        # The name is how MuJoCo finds the camera and how a tracker keeps each camera's state:
        # None or a number failed deep in the MJCF writer, "" in MuJoCo.
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"camera name must be a non-empty string, got {self.name!r}")
        if self.projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, got {self.projection!r}")
        size = (self.width, self.height)
        if not all(isinstance(n, numbers.Integral) and not isinstance(n, bool) and n > 0 for n in size):
            raise ValueError(f"image size must be positive integers, got {self.width!r}x{self.height!r}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for name in ("alpha_u", "alpha_v", "u0", "v0"):
            checks.number(name, getattr(self, name))
        if self.alpha_u == 0 or self.alpha_v == 0:  # negative is a mirrored image, zero no image
            raise ValueError(f"alpha_u and alpha_v must be nonzero, got {self.alpha_u!r}, {self.alpha_v!r}")
        pose = np.asarray(self.cam_from_world, dtype=float)
        if pose.shape != (4, 4):
            raise ValueError(f"cam_from_world must be a (4, 4) transform, got shape {pose.shape}")
        rotation = pose[:3, :3]
        # A projection of a scaled, sheared or mirrored frame is no camera's: say so here, not
        # in a tracker that cannot fit such an image.
        if not (np.isfinite(pose).all() and np.allclose(pose[3], (0.0, 0.0, 0.0, 1.0))
                and np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) and np.linalg.det(rotation) > 0):
            raise ValueError("cam_from_world must be a finite rigid transform (a rotation and a translation, "
                             "last row 0 0 0 1)")
        object.__setattr__(self, "cam_from_world", pose)
        # The intrinsics as the arrays a projection multiplies and adds (made once, not per call).
        object.__setattr__(self, "_pixel_scale", np.array((self.alpha_u, self.alpha_v)))
        object.__setattr__(self, "_principal_point", np.array((self.u0, self.v0)))

    # ------------------------------------------------------------------ construction
    @classmethod
    def look_at(
        cls,
        name: str,
        eye: np.ndarray,
        target: np.ndarray,
        up: np.ndarray = (0.0, 1.0, 0.0),
        *,
        width: int = 320,
        height: int = 240,
        fovy: float = 0.8,
        projection: str = "perspective",
        view_height: float = 0.25,
    ) -> Camera:
        """A camera at `eye` looking at `target`, square pixels, principal point centred.

        fovy : vertical field of view (rad), perspective cameras.
        view_height : height of the viewed region (m), orthographic cameras.
        """
        if not all(isinstance(n, numbers.Integral) and not isinstance(n, bool) for n in (width, height)):
            # Checked before the focal length is computed from them ("320" raised a TypeError there).
            raise ValueError(f"image size must be positive integers, got {width!r}x{height!r}")
        eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
        if any(v.shape != (3,) or not np.isfinite(v).all() for v in (eye, target, up)):
            raise ValueError(f"eye, target and up must be finite points (3,), got {eye}, {target}, {up}")
        forward = target - eye
        if np.linalg.norm(forward) < 1e-9:
            raise ValueError(f"camera eye and target must differ, both are {eye}")
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:
            raise ValueError("camera 'up' must not be parallel to the viewing direction")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        world_from_cam = np.eye(4)
        world_from_cam[:3, :3] = np.column_stack([right, down, forward])
        world_from_cam[:3, 3] = eye
        if projection == "perspective":
            if not 0 < checks.number("fovy", fovy) < np.pi:
                raise ValueError(f"fovy must be within (0, pi) rad, got {fovy!r}")
            alpha = (height / 2) / np.tan(fovy / 2)
        else:
            alpha = height / checks.number("view_height", view_height, positive=True, unit="m")
        return cls(
            name=name,
            width=width,
            height=height,
            alpha_u=alpha,
            alpha_v=alpha,
            u0=(width - 1) / 2,
            v0=(height - 1) / 2,
            cam_from_world=np.linalg.inv(world_from_cam),
            projection=projection,
        )

    # ------------------------------------------------------------------ properties
    @property
    def intrinsics(self) -> np.ndarray:
        """C of eq. 4, shape (2, 3)."""
        return np.array([[self.alpha_u, 0.0, self.u0], [0.0, self.alpha_v, self.v0]])

    @property
    def world_from_cam(self) -> np.ndarray:
        return np.linalg.inv(self.cam_from_world)

    @property
    def is_perspective(self) -> bool:
        return self.projection == "perspective"

    # ------------------------------------------------------------------ projection
    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) -> camera-frame points (n, 3)."""
        points = _as_points(points)
        return points @ self.cam_from_world[:3, :3].T + self.cam_from_world[:3, 3]

    def in_front(self, points: np.ndarray) -> np.ndarray:
        """Bool (n,): which world points lie in front of the camera (Z > 0)."""
        return self.to_camera(points)[:, 2] > 1e-9

    def project_camera_points(self, p_in_cam: np.ndarray) -> np.ndarray:
        """H[P] of eq. 4 for camera-frame points (n, 3): pixels (n, 2).

        Points behind a perspective camera (Z <= 0) have no image: their rows are NaN."""
        ideal = p_in_cam[:, :2]
        if self.is_perspective:
            z = p_in_cam[:, 2:3]
            # Every point in front (the nearest's depth tested: one call, not a test per point and
            # another of them all): the usual case, without the cost of a floating-point state change.
            if np.minimum.reduce(z, axis=None, initial=np.inf) > 1e-9:
                inv_z = 1.0 / z
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    inv_z = np.where(z > 1e-9, 1.0 / z, np.nan)
            ideal = ideal * inv_z
        # Broadcast over both columns (one product and one sum, not a stack of two).
        return ideal * self._pixel_scale + self._principal_point

    def project_in_front(self, p_in_cam: np.ndarray) -> np.ndarray:
        """`project_camera_points` of camera-frame points (n, 3) known to lie in front of the
        camera (perspective: every Z > 1e-9, which the caller has tested): the same pixels (n, 2),
        without the test."""
        ideal = p_in_cam[:, :2]
        if self.is_perspective:
            ideal = ideal * (1.0 / p_in_cam[:, 2:3])
        return ideal * self._pixel_scale + self._principal_point

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (n, 2) of world points (n, 3); NaN rows for points behind the camera
        (`in_front` tells which), never a silent wrong projection."""
        return self.project_camera_points(self.to_camera(points))

    def gradient_projection(self, p_in_cam: np.ndarray) -> np.ndarray:
        """The 2×3 matrices H = C·A of eq. 7 for camera-frame points (n, 3), shape (n, 2, 3).

        A is A_o (eq. 5) or A_p (eq. 6); H maps dP (camera frame) to d(pixel)."""
        n = len(p_in_cam)
        grad = np.zeros((n, 2, 3))
        if self.is_perspective:
            x, y, z = p_in_cam[:, 0], p_in_cam[:, 1], p_in_cam[:, 2]
            inv_z = 1.0 / z
            grad[:, 0, 0] = self.alpha_u * inv_z
            grad[:, 0, 2] = -self.alpha_u * x * inv_z * inv_z
            grad[:, 1, 1] = self.alpha_v * inv_z
            grad[:, 1, 2] = -self.alpha_v * y * inv_z * inv_z
        else:
            grad[:, 0, 0] = self.alpha_u
            grad[:, 1, 1] = self.alpha_v
        return grad

    def pixel_jacobian(self, p_in_cam: np.ndarray, dp_world: np.ndarray) -> np.ndarray:
        """d(pixel)/dq (n, 2, n_states) from world-frame kinematic Jacobians dP/dq (n, 3, n_states)."""
        rotated = np.einsum("ab,nbs->nas", self.cam_from_world[:3, :3], dp_world)
        return np.einsum("nab,nbs->nas", self.gradient_projection(p_in_cam), rotated)


def _as_points(points: np.ndarray) -> np.ndarray:
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"points must be numbers of shape (n, 3), got {type(points).__name__}") from err
    if arr.ndim == 1 and arr.shape[0] == 3:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {np.shape(points)}")
    return arr
