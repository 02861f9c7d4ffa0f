"""Pinhole cameras, their presets, and placing a camera in front of a body.

Camera frame (OpenCV): ``x`` right, ``y`` down, ``z`` forward along the
optical axis, metres. Pixels: origin at the top-left corner of the image,
``u`` right, ``v`` down.

Body points come in the body frame of :mod:`perception.body` (``x`` the
person's left, ``y`` up, ``z`` where they face, origin on the ground between
the feet). :func:`body_to_camera` puts a camera at ``z = distance`` in front
of the person, ``x = lateral`` to their left and ``y = height`` above the
ground, looking back toward them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """An undistorted pinhole camera.

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels.
        name: a label for sessions and messages.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    name: str = "camera"

    @classmethod
    def from_fov(cls, width: int, height: int, horizontal_fov_deg: float,
                 name: str = "camera") -> "PinholeCamera":
        """Square pixels, principal point at the centre, given horizontal FOV."""
        f = float((width / 2) / np.tan(np.deg2rad(horizontal_fov_deg) / 2))
        return cls(width, height, f, f, width / 2, height / 2, name)

    @property
    def horizontal_fov_deg(self) -> float:
        return float(np.rad2deg(2 * np.arctan(self.width / (2 * self.fx))))

    @property
    def vertical_fov_deg(self) -> float:
        return float(np.rad2deg(2 * np.arctan(self.height / (2 * self.fy))))

    @property
    def megapixels(self) -> float:
        return self.width * self.height / 1e6

    def project(self, points_cam) -> np.ndarray:
        """Pixels ``(..., 2)`` of camera-frame points ``(..., 3)``.

        Points at or behind the camera (``z <= 0``) and non-finite points
        project to NaN. Points outside the image are returned as computed;
        use :meth:`in_image` to test them.
        """
        p = np.asarray(points_cam, dtype=float)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
        uv = np.stack([u, v], axis=-1)
        uv[~(z > 0)] = np.nan
        return uv

    def in_image(self, pixels) -> np.ndarray:
        """Boolean ``(...)``: finite pixel inside ``[0, width) x [0, height)``."""
        uv = np.asarray(pixels, dtype=float)
        u, v = uv[..., 0], uv[..., 1]
        with np.errstate(invalid="ignore"):
            return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)


#: The paper's two cameras (§IV): a GoPro for the training data (0.9 MP,
#: 720p) and the robot's camera (2 MP, 1080p). Horizontal FOVs are the
#: effective ones *underwater*: behind a flat port refraction narrows a lens's
#: in-air FOV (tan of the half-angle shrinks by water's index, 1.33). GoPro
#: "wide" ≈ 118° in air becomes ≈ 94° as a distortion-corrected pinhole; a
#: typical 1080p USB/robot camera of ≈ 90° in air becomes ≈ 75°.
CAMERA_PRESETS: dict[str, PinholeCamera] = {
    "720p": PinholeCamera.from_fov(1280, 720, 94.0, name="720p"),
    "1080p": PinholeCamera.from_fov(1920, 1080, 75.0, name="1080p"),
}


def camera_preset(name: str) -> PinholeCamera:
    """A preset by name; raises :class:`~perception.errors.InputError` if unknown."""
    from .errors import InputError

    if name not in CAMERA_PRESETS:
        raise InputError(f"is {name!r} (expected one of {', '.join(CAMERA_PRESETS)})", "camera")
    return CAMERA_PRESETS[name]


def aim_at(distance, lateral, height, target_height) -> tuple[np.ndarray, np.ndarray]:
    """Pitch and yaw (radians) that point a camera at ``(0, target_height, 0)``.

    Arguments are as in :func:`body_to_camera` (arrays broadcast together).
    Returns ``(pitch, yaw)``.
    """
    distance, lateral, height, target_height = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (distance, lateral, height, target_height)))
    yaw = np.arctan2(lateral, distance)
    pitch = np.arctan2(height - target_height, np.hypot(distance, lateral))
    return pitch, yaw


def body_to_camera(points_body, distance, lateral=0.0, height=1.0, pitch=None, yaw=None,
                   roll=0.0, target_height=1.0) -> np.ndarray:
    """Camera-frame coordinates of body-frame points, vectorised over ``N``.

    The camera sits at body-frame position ``(lateral, height, distance)``.
    With ``yaw = pitch = roll = 0`` its optical axis points along the body's
    ``-z`` (straight back at the person), its ``x`` (image right) along the
    body's ``+x`` (the person's left) and its ``y`` (image down) along ``-y``.

    Args:
        points_body: ``(N, K, 3)`` (or ``(K, 3)``, shared by all ``N``) points.
        distance: ``(N,)`` or scalar, metres in front of the person.
        lateral: ``(N,)`` or scalar, metres toward the person's left.
        height: ``(N,)`` or scalar, camera height above the ground, metres.
        pitch: radians, positive tilts the camera down. ``None``: aim at
            ``target_height`` (see :func:`aim_at`).
        yaw: radians, positive turns the optical axis toward the person's
            right (``-x``). ``None``: aim at the person's vertical axis.
        roll: radians, a right-handed turn of the camera about its optical
            axis (its ``x`` axis toward its ``y``).
        target_height: where ``pitch=None`` aims, metres above the ground.

    Returns:
        ``(N, K, 3)`` camera-frame points.
    """
    pts = np.asarray(points_body, dtype=float)
    distance = np.atleast_1d(np.asarray(distance, dtype=float))
    n = max(len(distance), len(pts) if pts.ndim == 3 else 1)
    distance, lateral, height, roll, target_height = (
        np.broadcast_to(np.asarray(a, dtype=float), (n,))
        for a in (distance, lateral, height, roll, target_height))
    auto_pitch, auto_yaw = aim_at(distance, lateral, height, target_height)
    pitch = auto_pitch if pitch is None else np.broadcast_to(np.asarray(pitch, dtype=float), (n,))
    yaw = auto_yaw if yaw is None else np.broadcast_to(np.asarray(yaw, dtype=float), (n,))
    if pts.ndim == 2:
        pts = np.broadcast_to(pts, (n,) + pts.shape)

    cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    # Camera axes in body coordinates: pitch about the camera's x, then yaw about body y.
    forward = np.stack([-sy * cp, -sp, -cy * cp], -1)
    right = np.stack([cy, np.zeros(n), -sy], -1)
    down = np.cross(forward, right)
    cr, sr = np.cos(roll)[:, None], np.sin(roll)[:, None]
    right, down = cr * right + sr * down, cr * down - sr * right
    axes = np.stack([right, down, forward], 1)  # (N, 3, 3): rows = camera axes
    centre = np.stack([lateral, height, distance], -1)
    return np.einsum("nij,nkj->nki", axes, pts - centre[:, None])


__all__ = ["CAMERA_PRESETS", "PinholeCamera", "aim_at", "body_to_camera", "camera_preset"]
