"""Draw a hand model's projected link axes and fingertips over a camera image (for eyes)."""

from __future__ import annotations

import cv2
import numpy as np

from tracker.camera import Camera
from tracker.hand_model import HandModel


def draw_model(image: np.ndarray, model: HandModel, camera: Camera, q: np.ndarray,
               colour: tuple[int, int, int] = (0, 0, 255)) -> np.ndarray:
    """A BGR copy of `image` (grey or BGR) with the model at state q drawn over it."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()
    pose = model.forward(q)
    segments = model.link_segments(pose)
    uv = camera.project(segments.reshape(-1, 3)).reshape(-1, 2, 2)
    for (u0, v0), (u1, v1) in uv:
        if np.isfinite([u0, v0, u1, v1]).all():
            cv2.line(out, (round(u0), round(v0)), (round(u1), round(v1)), colour, 1, cv2.LINE_AA)
    for u, v in camera.project(model.tips(pose)):
        if np.isfinite([u, v]).all():
            cv2.circle(out, (round(u), round(v)), 2, colour, -1, cv2.LINE_AA)
    return out
