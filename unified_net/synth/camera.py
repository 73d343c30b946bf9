"""Camera model: a pinhole with radial distortion, its pose, projection and pixel rays.

In: intrinsics (image width, height in pixels, horizontal field of view in radians, k1, k2)
and pose (optical centre in world metres, yaw / pitch / roll in radians). Out: world points
(N, 3) metres -> pixels uv (N, 2) and depth (N,) metres; pixel grids -> undistorted
normalised coordinates or world ray directions (float32). sample_camera draws a robot's head
camera over a league's field. Pixels follow the project's grid convention (see heads.common).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from unified_net.core.field import FieldSpec

NEAR = 0.05  # metres: geometry closer to the camera plane is not drawn


@lru_cache(maxsize=256)
def _radial_limit(k1: float, k2: float) -> tuple[float, float]:
    """Camera._radial_limit for distortion k1, k2 (cached: the grid of every frame asks)."""
    if k1 == 0.0 and k2 == 0.0:
        return math.inf, math.inf
    r = np.linspace(0.0, 6.0, 6001)
    slope = 1 + 3 * k1 * r**2 + 5 * k2 * r**4
    low = np.nonzero(slope < 0.1)[0]
    if len(low) == 0:
        return math.inf, math.inf
    r_lim = float(r[low[0]])
    return r_lim, r_lim * (1 + k1 * r_lim**2 + k2 * r_lim**4)


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with radial distortion. Intrinsics from the horizontal field of view:
    fx = fy = (width / 2) / tan(hfov / 2), principal point at the image centre. Pose: optical
    centre `position` (x, y, z) in world metres, `yaw` (pan, radians, 0 looks along +x,
    positive turns left), `pitch` (tilt, positive looks down), `roll` (about the optical axis).
    Distortion on normalised coordinates: r_d = r (1 + k1 r^2 + k2 r^4), continued linearly
    beyond the radius where it stops growing, so that no far point folds back into view."""

    width: int
    height: int
    hfov: float
    position: tuple[float, float, float]
    yaw: float
    pitch: float
    roll: float = 0.0
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self) -> None:
        # Plain Python floats: numpy float64 scalars would promote every float32 pixel array.
        for name in ("hfov", "yaw", "pitch", "roll", "k1", "k2"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))

    @cached_property
    def fx(self) -> float:
        return self.width / 2.0 / math.tan(self.hfov / 2.0)

    @property
    def cx(self) -> float:
        return self.width / 2.0

    @property
    def cy(self) -> float:
        return self.height / 2.0

    @cached_property
    def rotation(self) -> np.ndarray:
        """(3, 3) world -> camera; rows are the camera's right, down and forward axes."""
        cy, sy, cp, sp = math.cos(self.yaw), math.sin(self.yaw), math.cos(self.pitch), math.sin(self.pitch)
        forward = np.array([cp * cy, cp * sy, -sp])
        right = np.array([sy, -cy, 0.0])
        down = np.cross(forward, right)
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        return np.stack([cr * right + sr * down, -sr * right + cr * down, forward])

    @property
    def _radial_limit(self) -> tuple[float, float]:
        """(r_lim, r_d(r_lim)): where d r_d / d r falls to 0.1 (inf when it never does)."""
        return _radial_limit(self.k1, self.k2)

    def distort(self, r: np.ndarray) -> np.ndarray:
        """Undistorted normalised radius -> distorted radius (monotonic)."""
        r_lim, rd_lim = self._radial_limit
        rd = r * (1 + self.k1 * r**2 + self.k2 * r**4)
        if math.isinf(r_lim):
            return rd
        return np.where(r <= r_lim, rd, rd_lim + (r - r_lim))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world -> (N, 3) camera coordinates (x right, y down, z forward)."""
        return (np.asarray(points, dtype=np.float64) - np.asarray(self.position)) @ self.rotation.T

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> (uv (N, 2) pixels, depth (N,) metres along the optical
        axis). Points with depth <= NEAR get uv = nan."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        behind = z <= NEAR
        xy = pc[:, :2] / np.where(behind, 1.0, z)[:, None]  # normalised coordinates
        if self.k1 or self.k2:
            r2 = np.einsum("ni,ni->n", xy, xy)
            if r2.max(initial=0.0) <= self._radial_limit[0] ** 2:  # the polynomial part only
                xy *= (1 + self.k1 * r2 + self.k2 * r2 * r2)[:, None]
            else:
                r = np.sqrt(r2)
                xy *= (self.distort(r) / np.maximum(r, 1e-12))[:, None]
        uv = xy * self.fx + (self.cx, self.cy)
        uv[behind] = np.nan
        return uv, z

    def undistort_radius(self, rd: np.ndarray) -> np.ndarray:
        """Distorted normalised radius -> undistorted radius (inverse of `distort`)."""
        r_lim = self._radial_limit[0]
        top = 6.0 if math.isinf(r_lim) else r_lim + 1.0
        r = np.linspace(0.0, top, 4001)
        return np.interp(rd, self.distort(r), r)

    def pixel_rays(self, xs: np.ndarray | None = None, ys: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World ray directions (not normalised) through the image points of the grid
        xs x ys (pixel coordinates; default: every pixel centre): three (len(ys), len(xs))
        float32 arrays dx, dy, dz."""
        xs = np.arange(self.width) + 0.5 if xs is None else np.asarray(xs, float)
        ys = np.arange(self.height) + 0.5 if ys is None else np.asarray(ys, float)
        xn, yn = self.undistorted_grid(xs, ys)
        rot = self.rotation.astype(np.float32)
        shape = (len(ys), len(xs))
        return tuple(np.broadcast_to(xn * rot[0, i] + yn * rot[1, i] + rot[2, i], shape) for i in range(3))

    def undistorted_grid(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates xs (W,), ys (H,) -> undistorted normalised camera coordinates
        (xn, yn) of the grid xs x ys, float32: (1, W) and (H, 1) without distortion, else
        both (H, W)."""
        xn = ((np.asarray(xs, float) - self.cx) / self.fx).astype(np.float32)[None, :]
        yn = ((np.asarray(ys, float) - self.cy) / self.fx).astype(np.float32)[:, None]
        if self.k1 or self.k2:
            # The factor depends on the radius only: on a grid symmetric about the principal
            # point (even image sizes) one quadrant is computed and mirrored.
            qw, qh = _mirror_half(xn[0]), _mirror_half(yn[:, 0])
            qx, qy = xn[:, :qw], yn[:qh]
            factor = _mirrored(_mirrored(self._undistort_factor(qx * qx + qy * qy), xn.shape[1], 1), yn.shape[0], 0)
            xn, yn = xn * factor, yn * factor
        return xn, yn

    def _undistort_factor(self, rd2: np.ndarray) -> np.ndarray:
        """Squared distorted normalised radii (float32, any shape) -> r / r_d (float32), the
        factor that undistorts normalised coordinates. A table over r_d (4096 entries,
        linearly interpolated) instead of a search per pixel, which cost more than the rest
        of the ray set-up; rays reproject onto their pixels as closely as with a search."""
        rd = np.sqrt(rd2)
        top = max(float(rd.max()), 1e-6)
        nodes = np.linspace(0.0, top, 4096)
        table = (self.undistort_radius(nodes) / np.maximum(nodes, 1e-12)).astype(np.float32)
        table[0] = 1.0  # r / r_d -> 1 at the centre, where d r_d / d r = 1
        pos = rd * np.float32(4095 / top)
        idx = np.minimum(pos.astype(np.intp), 4094)
        frac = np.subtract(pos, idx, dtype=np.float32)  # int - float32 would promote to float64
        return np.take(table, idx) + frac * np.take(np.diff(table), idx)

    def to_dict(self) -> dict:
        return {
            "width": self.width, "height": self.height, "hfov_deg": round(math.degrees(self.hfov), 4),
            "fx": round(self.fx, 4), "fy": round(self.fx, 4), "cx": self.cx, "cy": self.cy,
            "k1": round(self.k1, 6), "k2": round(self.k2, 6),
            "position": [round(float(v), 4) for v in self.position],
            "yaw": round(self.yaw, 5), "pitch": round(self.pitch, 5), "roll": round(self.roll, 5),
        }


def _mirror_half(v: np.ndarray) -> int:
    """Coordinates v (N,) -> how many leading ones determine all of them by v[N - 1 - i] = -v[i]:
    ceil(N / 2) when v is symmetric about 0, else N."""
    return -(-len(v) // 2) if np.array_equal(v[::-1], -v) else len(v)


def _mirrored(half: np.ndarray, n: int, axis: int) -> np.ndarray:
    """Undo _mirror_half along an axis: the leading part (k along axis) of an array that is
    symmetric along it -> the whole array (n along axis)."""
    k = half.shape[axis]
    if k == n:
        return half
    rest = np.flip(np.take(half, np.arange(n - k), axis=axis), axis=axis)
    return np.concatenate([half, rest], axis=axis)


def sample_camera(rng: np.random.Generator, spec: FieldSpec, width: int, height: int) -> Camera:
    """A robot's head camera somewhere on the carpet, looking down at the field."""
    u = rng.uniform
    hfov = math.radians(u(55, 95))
    k1 = u(-0.22, 0.0) if hfov > math.radians(70) else u(-0.06, 0.02)
    k2 = u(-0.02, 0.02) if k1 else 0.0
    cam = Camera(width, height, hfov, (u(-spec.length / 2, spec.length / 2), u(-spec.width / 2 - 0.3, spec.width / 2 + 0.3), u(*spec.camera_height)),
                 yaw=u(-math.pi, math.pi), pitch=u(0.12, 0.85), roll=rng.normal(0, 0.03), k1=k1, k2=k2)
    # Keep the distortion monotonic well beyond the image corner.
    corner = math.hypot(width / 2, height / 2) / cam.fx
    while math.isfinite(cam._radial_limit[0]) and cam._radial_limit[0] < 1.25 * corner:
        cam = Camera(width, height, hfov, cam.position, cam.yaw, cam.pitch, cam.roll, cam.k1 / 2, cam.k2 / 2)
    return cam
