"""Camera: eq. 4 projection, eq. 5/6 gradient projection, points behind the camera, look_at."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tracker import Camera, HandModel


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def _random_camera(rng: np.random.Generator, projection: str) -> Camera:
    pose = np.eye(4)
    pose[:3, :3] = _random_rotation(rng)
    pose[:3, 3] = rng.uniform(-0.5, 0.5, size=3)
    scale = 400.0 if projection == "perspective" else 900.0
    return Camera(
        name="cam",
        width=320,
        height=240,
        alpha_u=scale * rng.uniform(0.8, 1.2),
        alpha_v=scale * rng.uniform(0.8, 1.2),
        u0=rng.uniform(140, 180),
        v0=rng.uniform(100, 140),
        cam_from_world=pose,
        projection=projection,
    )


def _points_in_front(rng: np.random.Generator, cam: Camera, n: int) -> np.ndarray:
    """World points whose camera-frame depth is in [0.2, 1.0] m."""
    p_cam = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0.2, 1.0, n)])
    wfc = cam.world_from_cam
    return p_cam @ wfc[:3, :3].T + wfc[:3, 3]


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_project_matches_eq4(projection: str, rng: np.random.Generator) -> None:
    for _ in range(20):
        cam = _random_camera(rng, projection)
        world = _points_in_front(rng, cam, 50)
        rot, t = cam.cam_from_world[:3, :3], cam.cam_from_world[:3, 3]
        p = np.array([rot @ w + t for w in world])
        np.testing.assert_allclose(cam.to_camera(world), p, atol=1e-12)
        x, y, z = p.T
        if projection == "perspective":
            expected = np.column_stack([cam.alpha_u * x / z + cam.u0, cam.alpha_v * y / z + cam.v0])
        else:
            expected = np.column_stack([cam.alpha_u * x + cam.u0, cam.alpha_v * y + cam.v0])
        # The same through the intrinsic matrix C of eq. 4: H[P] = C P̄.
        p_bar = (
            np.column_stack([x / z, y / z, np.ones_like(x)])
            if projection == "perspective"
            else (np.column_stack([x, y, np.ones_like(x)]))
        )
        uv = cam.project(world)
        assert uv.shape == (50, 2)
        np.testing.assert_allclose(uv, expected, rtol=0, atol=1e-9)
        np.testing.assert_allclose(uv, p_bar @ cam.intrinsics.T, rtol=0, atol=1e-9)
        np.testing.assert_allclose(cam.project_camera_points(p), expected, rtol=0, atol=1e-9)
        # Points known to lie in front: the same pixels without the depth test, bit for bit.
        np.testing.assert_array_equal(cam.project_in_front(p), cam.project_camera_points(p))
        assert np.all(cam.in_front(world))
    assert cam.intrinsics.shape == (2, 3)
    # A single point (3,) is accepted as one row.
    assert cam.project(world[0]).shape == (1, 2)


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_gradient_projection_matches_eq5_eq6_and_differences(projection: str, rng: np.random.Generator) -> None:
    h = 1e-6
    for _ in range(20):
        cam = _random_camera(rng, projection)
        p = cam.to_camera(_points_in_front(rng, cam, 40))
        grad = cam.gradient_projection(p)
        assert grad.shape == (40, 2, 3)
        x, y, z = p.T
        for i in range(len(p)):
            if projection == "perspective":
                a = np.array([[1 / z[i], 0, -x[i] / z[i] ** 2], [0, 1 / z[i], -y[i] / z[i] ** 2], [0, 0, 0]])
            else:
                a = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 0]])
            np.testing.assert_allclose(grad[i], cam.intrinsics @ a, rtol=1e-12, atol=1e-12)
        fd = np.empty_like(grad)
        for k in range(3):
            dp = np.zeros(3)
            dp[k] = h
            fd[:, :, k] = (cam.project_camera_points(p + dp) - cam.project_camera_points(p - dp)) / (2 * h)
        rel = np.abs(grad - fd).max() / np.abs(fd).max()
        assert rel < 1e-6, f"{projection}: gradient projection vs differences, relative error {rel:.3g}"


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_pixel_jacobian_of_fingertips_matches_differences(projection: str, rng: np.random.Generator) -> None:
    """H · R · dP/dq (eq. 7, world-frame kinematic Jacobians) against differences of project(tips(q))."""
    model = HandModel.full()
    cam = Camera.look_at("cam", (0.3, 0.45, -0.35), (0.0, 0.1, 0.0), projection=projection, view_height=0.3)
    chains = np.arange(len(model.chains))
    h = 1e-6
    for _ in range(20):
        q = model.sample_state(rng)
        pose = model.forward(q)
        tips = model.tips(pose)
        jac = cam.pixel_jacobian(cam.to_camera(tips), model.point_jacobian(q, pose, chains, model.tip_frame, tips))
        fd = np.empty_like(jac)
        for k in range(model.n_states):
            dq = np.zeros(model.n_states)
            dq[k] = h
            fd[:, :, k] = (
                cam.project(model.tips(model.forward(q + dq))) - cam.project(model.tips(model.forward(q - dq)))
            ) / (2 * h)
        rel = np.abs(jac - fd).max() / np.abs(fd).max()
        assert rel < 1e-6, f"pixel Jacobian relative error {rel:.3g}"


def test_points_behind_perspective_camera_are_nan(rng: np.random.Generator) -> None:
    cam = _random_camera(rng, "perspective")
    wfc = cam.world_from_cam
    p_cam = np.array([[0.1, 0.0, 0.5], [0.1, -0.1, -0.5], [0.0, 0.0, 0.0], [0.05, 0.02, 1e-12], [0.0, 0.1, 2.0]])
    world = p_cam @ wfc[:3, :3].T + wfc[:3, 3]
    uv = cam.project(world)
    front = cam.in_front(world)
    np.testing.assert_array_equal(front, [True, False, False, False, True])
    assert np.all(np.isnan(uv[~front])), uv
    assert np.all(np.isfinite(uv[front])), uv
    # The same rule for camera-frame points.
    assert np.all(np.isnan(cam.project_camera_points(p_cam)[~front]))
    # Orthographic projection images every point, but still reports which lie in front.
    ortho = dataclasses.replace(cam, projection="orthographic")
    assert np.all(np.isfinite(ortho.project(world)))
    np.testing.assert_array_equal(ortho.in_front(world), front)


def test_look_at(rng: np.random.Generator) -> None:
    for _ in range(30):
        target = rng.uniform(-0.2, 0.2, size=3)
        eye = target + rng.normal(size=3) * 0.5
        eye[1] = abs(eye[1]) + 0.05 + target[1]
        dist = np.linalg.norm(eye - target)
        for projection in ("perspective", "orthographic"):
            cam = Camera.look_at("c", eye, target, projection=projection, fovy=0.8, view_height=0.25)
            rot = cam.cam_from_world[:3, :3]
            np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
            assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-12)
            np.testing.assert_array_equal(cam.cam_from_world[3], [0, 0, 0, 1])
            np.testing.assert_allclose(cam.to_camera(eye), [[0, 0, 0]], atol=1e-12)
            np.testing.assert_allclose(cam.to_camera(target), [[0, 0, dist]], atol=1e-12)
            np.testing.assert_allclose(cam.project(target), [[cam.u0, cam.v0]], atol=1e-9)
            assert (cam.u0, cam.v0) == ((cam.width - 1) / 2, (cam.height - 1) / 2)
            assert cam.alpha_u == cam.alpha_v
            # World up is image up (smaller v); right of the view is larger u.
            forward = (target - eye) / dist
            right = np.cross(forward, [0.0, 1.0, 0.0])
            right /= np.linalg.norm(right)
            up = np.cross(right, forward)
            uv = cam.project(np.array([target + 0.01 * up, target + 0.01 * right]))
            assert uv[0, 1] < cam.v0 - 1 and abs(uv[0, 0] - cam.u0) < 1e-6
            assert uv[1, 0] > cam.u0 + 1 and abs(uv[1, 1] - cam.v0) < 1e-6
            # The top edge of the view lands on the top edge of the image (v = -0.5).
            if projection == "perspective":
                edge = eye + np.cos(0.4) * forward + np.sin(0.4) * up
            else:
                edge = target + 0.125 * up
            assert cam.project(edge)[0, 1] == pytest.approx(-0.5, abs=1e-9)


def test_look_at_rejects_up_along_view() -> None:
    with pytest.raises(ValueError, match="up"):
        Camera.look_at("c", (0.0, 1.0, 0.0), (0.0, 0.0, 0.0))


def test_camera_rejects_bad_arguments() -> None:
    good = dict(
        name="c", width=320, height=240, alpha_u=300.0, alpha_v=300.0, u0=159.5, v0=119.5, cam_from_world=np.eye(4)
    )
    Camera(**good)
    with pytest.raises(ValueError, match="projection"):
        Camera(**good, projection="fisheye")
    for pose in [np.eye(4)[:3], np.zeros(4), np.zeros((4, 4, 1)), np.eye(3)]:
        with pytest.raises(ValueError, match=r"\(4, 4\)"):
            Camera(**{**good, "cam_from_world": pose})
    for size in [dict(width=0), dict(height=-5)]:
        with pytest.raises(ValueError, match="image size"):
            Camera(**{**good, **size})
    cam = Camera(**good)
    for bad in [np.zeros((4, 2)), np.zeros((2, 3, 1)), np.zeros(4)]:
        with pytest.raises(ValueError, match=r"\(n, 3\)"):
            cam.project(bad)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.width = 10  # type: ignore[misc]
