"""An honest synthetic stereo scene: a textured ground plane (z = 0) seen by a
rectified pair 1.5 m up, pitched 30 deg down, rendered by exact ray-plane
intersection and bilinear texture lookup, so the true camera poses are known."""

from __future__ import annotations

import cv2
import numpy as np
from sunsync.datasets.records import CameraInfo

WIDTH, HEIGHT, F_PX, BASELINE_M = 480, 360, 380.0, 0.2
TEXEL_M = 0.01
HEIGHT_M, PITCH_RAD = 1.5, np.radians(30.0)


def texture(seed: int, size: int = 4096) -> np.ndarray:
    """Blurred multi-scale noise (41 m square at 1 cm texels): corners at every scale."""
    rng = np.random.default_rng(seed)
    tex = np.zeros((size, size), np.float32)
    for cells, weight in ((64, 0.5), (256, 0.3), (1024, 0.2)):
        small = rng.random((cells, cells)).astype(np.float32)
        tex += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    tex = cv2.GaussianBlur(tex, (0, 0), 1.0)
    return np.clip((tex - tex.min()) / (tex.max() - tex.min()) * 255, 0, 255).astype(np.float32)


def camera_pose(x_m: float, y_m: float, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """R_world_optical and the left camera centre for a rover at (x, y, yaw)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    cp, sp = np.cos(PITCH_RAD), np.sin(PITCH_RAD)
    z = np.array([cp * c, cp * s, -sp])
    x = np.array([s, -c, 0.0])
    y = np.cross(z, x)
    return np.column_stack([x, y, z]), np.array([x_m, y_m, HEIGHT_M])


def render(tex: np.ndarray, r_wc: np.ndarray, centre: np.ndarray) -> np.ndarray:
    u, v = np.meshgrid(np.arange(WIDTH) + 0.0, np.arange(HEIGHT) + 0.0)
    d = np.stack([(u - WIDTH / 2) / F_PX, (v - HEIGHT / 2) / F_PX, np.ones_like(u)], axis=-1)
    dw = d @ r_wc.T
    lam = np.where(dw[..., 2] < -1e-6, -centre[2] / np.minimum(dw[..., 2], -1e-6), np.nan)
    px = centre[0] + lam * dw[..., 0]
    py = centre[1] + lam * dw[..., 1]
    half = tex.shape[0] * TEXEL_M / 2
    mx = ((px + half) / TEXEL_M).astype(np.float32)
    my = ((py + half) / TEXEL_M).astype(np.float32)
    img = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderValue=0.0)
    return np.nan_to_num(img).astype(np.uint8)


def pair(tex: np.ndarray, x_m: float, y_m: float, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    r_wc, c = camera_pose(x_m, y_m, yaw_rad)
    return render(tex, r_wc, c), render(tex, r_wc, c + r_wc[:, 0] * BASELINE_M)


def camera_infos() -> tuple[CameraInfo, CameraInfo]:
    k = (F_PX, 0.0, WIDTH / 2, 0.0, F_PX, HEIGHT / 2, 0.0, 0.0, 1.0)
    r = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)

    def info(frame: str, tx: float) -> CameraInfo:
        p = (F_PX, 0.0, WIDTH / 2, tx, 0.0, F_PX, HEIGHT / 2, 0.0, 0.0, 0.0, 1.0, 0.0)
        return CameraInfo(0, frame, WIDTH, HEIGHT, "plumb_bob", (0.0,) * 5, k, r, p)

    return info("left", 0.0), info("right", -F_PX * BASELINE_M)
