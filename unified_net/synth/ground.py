"""The ground pass: floor and hall walls ray-cast for every pixel of a frame.

In: a World (field texture variant, colours, room size in metres, wall texture, white balance)
and a Camera. Out: image (H, W, 3) float32 BGR already times the white balance, and seg (H, W)
uint8 (0 background, 1 field, 2 lines) of the floor as seen, before any object is drawn.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from unified_net.synth.camera import Camera
from unified_net.synth.field import field_texture
from unified_net.synth.world import World


@lru_cache(maxsize=8)
def _ground_grid(width: int, height: int, hfov: float, k1: float, k2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undistorted normalised coordinates of the half-resolution ray grid of ground_and_walls,
    read-only float32: (gh, gw, 2) interleaved and xn, yn (gh, gw) apart. Samples sit at pixel
    coordinates -1, 1, 3, ... (a 2x bilinear resize puts them exactly on the pixel centres,
    with one spare sample beyond every border). Cached per intrinsics: a match keeps its lens."""
    cam = Camera(width, height, hfov, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, k1, k2)
    gw, gh = -(-width // 2) + 2, -(-height // 2) + 2
    xn, yn = cam.undistorted_grid(2.0 * np.arange(gw) - 1, 2.0 * np.arange(gh) - 1)
    xn, yn = (np.ascontiguousarray(np.broadcast_to(a, (gh, gw))) for a in (xn, yn))
    grid = cv2.merge([xn, yn])
    for a in (grid, xn, yn):
        a.flags.writeable = False
    return grid, xn, yn


def _grid_band(rows: np.ndarray, gh: int, h: int) -> tuple[int, int, int, int]:
    """Ascending indices of the ray-grid rows (of gh) that matter -> (r0, r1, y0, y1): the grid
    band r0:r1 with one spare row each side, and the pixel rows y0:y1 (of h) it covers. A 2x
    resize of the band alone puts its row i on pixel row 2 r0 - 2 + i, exactly as a resize of
    the whole grid would, except on the band's first and last rows: those are spare-row
    pixels, which interpolate only between rows that do not matter."""
    r0, r1 = max(0, int(rows[0]) - 1), min(gh, int(rows[-1]) + 2)
    return r0, r1, max(0, 2 * r0 - 2), min(h, 2 * r1 - 2)


def _upsample_band(band: np.ndarray, r0: int, y0: int, y1: int, w: int) -> np.ndarray:
    """Grid band (rows r0.., gw, C) -> its bilinear 2x upsampling on pixel rows y0:y1, (y1 - y0, w, C)."""
    up = cv2.resize(band, (2 * band.shape[1], 2 * band.shape[0]), interpolation=cv2.INTER_LINEAR)
    return up[y0 - (2 * r0 - 2):y1 - (2 * r0 - 2), 2:w + 2]


def ground_and_walls(world: World, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast floor and walls: (image (H, W, 3) float32 BGR, already times the white
    balance world.gain, seg (H, W) uint8).

    The rays are cast on a half-resolution grid and the texture coordinates upsampled
    bilinearly (the pixel -> floor map is smooth; the error is a small fraction of a pixel
    footprint below the horizon). Image and masks come from the same full-resolution
    texture lookup, so they agree exactly with each other. The floor is looked up only on
    the pixel rows that can show floor, the walls only on those that can show a wall."""
    w, h = cam.width, cam.height
    grid, xn, yn = _ground_grid(w, h, cam.hfov, cam.k1, cam.k2)
    gh, gw = grid.shape[:2]
    px, py, pz = cam.position
    lx, ly, wall_h = world.room
    tex = field_texture(world.spec.name, world.texture_variant)
    inv = 1.0 / tex.res
    # The ray through (xn, yn) is m (xn, yn, 1) in the world; it meets the floor at
    # (px, py) + pz (dx, dy) / (-dz), so the texture coordinates of the hit are a homography
    # of (xn, yn) with denominator -dz (one OpenCV call for the whole grid).
    m = cam.rotation.T
    down = -m[2]
    hom = np.stack([((px - tex.x0) * inv - 0.5) * down + pz * inv * m[0], ((py - tex.y0) * inv - 0.5) * down + pz * inv * m[1], down])
    maps = cv2.perspectiveTransform(grid, hom)  # (gh, gw, 2) texel x, y
    # > 0 exactly where the ray meets the floor inside the room, i.e. before any wall; in
    # texels (the world origin sits at texel -x0 / res - 0.5). Rays at or above the horizon
    # (-dz <= 1e-6) see a wall or the ceiling.
    margin = np.minimum(lx * inv - np.abs(maps[..., 0] + (0.5 + tex.x0 * inv)), ly * inv - np.abs(maps[..., 1] + (0.5 + tex.y0 * inv)))
    margin = np.where(xn * down[0] + yn * down[1] > 1e-6 - down[2], margin, np.float32(-1.0))
    ground = cv2.resize(margin, (2 * gw, 2 * gh), interpolation=cv2.INTER_LINEAR)[2:h + 2, 2:w + 2] > 0

    # Every pixel outside the floor rows shows a wall (see _grid_band), so the image is
    # filled there by the walls below.
    image = np.empty((h, w, 3), np.float32)
    seg = np.zeros((h, w), np.uint8)
    floor_rows = np.nonzero(margin.max(axis=1) > 0)[0]
    if len(floor_rows):
        r0, r1, y0, y1 = _grid_band(floor_rows, gh, h)
        looked = cv2.remap(tex.texels, _upsample_band(maps[r0:r1], r0, y0, y1, w), None, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=(128, 0, 0, 0))
        # colour = grass * shade * g + line * l + floor * (1 - g - l) with the grass shade
        # 1 + k (raw / 255 - 0.5): linear in the channels (shade premultiplied), one 3x4 affine
        # transform that also applies the white balance (it commutes with everything up to the
        # vignette, so every colour of the frame is drawn already balanced).
        k = world.grass_contrast
        g, ln, fl = world.grass / 255, world.line / 255, world.floor
        mix = np.stack([g * k, g * (1 - k / 2) - fl / 255, ln - fl / 255, fl], axis=1) * world.gain[:, None]
        # (OpenCV's 3 -> 3 channel transform is several times faster than its 4 -> 3 one.)
        cv2.transform(cv2.cvtColor(looked, cv2.COLOR_BGRA2BGR).astype(np.float32), mix.astype(np.float32), dst=image[y0:y1])
        # seg: 1 where the carpet covers more than half the pixel, 2 where the lines do.
        _, carpet = cv2.threshold(cv2.extractChannel(looked, 3), 127, 1, cv2.THRESH_BINARY)
        _, lines = cv2.threshold(cv2.extractChannel(looked, 2), 127, 1, cv2.THRESH_BINARY)
        cv2.add(carpet, lines, dst=seg[y0:y1])
        np.multiply(seg, ground, out=seg)

    wall_rows = np.nonzero(margin.min(axis=1) <= 0)[0]
    if len(wall_rows):
        r0, r1, y0, y1 = _grid_band(wall_rows, gh, h)
        sx, sy, sz = cv2.split(cv2.transform(grid[r0:r1], m.astype(np.float32)))  # ray directions
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = (np.copysign(lx, sx) - px) / sx
            ty = (np.copysign(ly, sy) - py) / sy
        tw = np.minimum(np.minimum(tx, ty), 4 * (lx + ly))
        wx, wy, wz = px + tw * sx, py + tw * sy, pz + tw * sz
        # Along-wall coordinate: x + y runs continuously round the corners; the y walls are
        # shifted by a perimeter so that opposite walls show different parts of the strip.
        along = wx + wy + np.where(tx < ty, 0.0, 2 * (lx + ly))
        wt = world.wall_texture
        wmx = ((along + (lx + ly)) * (wt.shape[1] / (4 * (lx + ly))) - 0.5).astype(np.float32)
        wmy = np.clip((wall_h - wz) * (wt.shape[0] / wall_h) - 0.5, -1, wt.shape[0]).astype(np.float32)
        walls = cv2.multiply(cv2.remap(wt, wmx, wmy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), tuple(world.gain.tolist()) + (0.0,))
        cv2.copyTo(_upsample_band(walls, r0, y0, y1, w), np.logical_not(ground[y0:y1]).view(np.uint8), image[y0:y1])
    return image, seg
