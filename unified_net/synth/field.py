"""The league's field for the renderer: its dimensions by name and the top-down field texture.

In: a league name ("kid": 9 x 6 m field, "adult": 14 x 9 m). Out: its FieldSpec (league_spec:
the dimensions and markings of unified_net.core.field; an unknown name is a SynthError) and a
FieldTexture: (rows, cols, 4) uint8 texels of TEXTURE_RES metres (grass shade, grass, lines,
carpet coverage). Also SynthError, raised by every synth module on bad input.

World frame: metres, origin at the centre mark, x along the field towards a goal, y to the
left, z up.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from unified_net.core.field import LEAGUES, FieldSpec, field_lines

TEXTURE_RES = 0.01  # metres per texel of the top-down field texture
TEXTURE_MARGIN = 2.0  # metres of floor beyond the carpet kept in the texture


class SynthError(ValueError):
    """Bad input to the renderer or a synthetic dataset folder that cannot be read; the
    message names the file or argument and the problem."""


def league_spec(league: str) -> FieldSpec:
    if league not in LEAGUES:
        raise SynthError(f"unknown league {league!r}; known leagues: {', '.join(LEAGUES)}")
    return LEAGUES[league]


@dataclass(frozen=True)
class FieldTexture:
    """Top-down texture of the hall floor around the carpet, uint8 channels: grass shade
    (128 = mean, stripes + noise) times grass coverage / 255, grass coverage, line coverage
    (255 = full; grass + line <= 255, the rest is hall floor), carpet coverage (grass + line,
    what the field mask thresholds; a fourth channel also makes cv2.remap about twice as fast
    as three). With the shade premultiplied, every colour is a linear function of the first
    three channels. Texel (row, col) is centred on world (x0 + (col + 0.5) res, y0 + (row + 0.5) res)."""

    texels: np.ndarray
    x0: float
    y0: float
    res: float


STRIPE_WEIGHTS = (0.5, 0.25, 0.0)  # texture variants: share of mowing stripes in the grass shade


@lru_cache(maxsize=6)
def field_texture(league: str, variant: int = 0) -> FieldTexture:
    """The texture of a league's field (variant: index into STRIPE_WEIGHTS), built once per
    process from a fixed seed."""
    spec = league_spec(league)
    res = TEXTURE_RES
    half_x = spec.length / 2 + spec.border + TEXTURE_MARGIN
    half_y = spec.width / 2 + spec.border + TEXTURE_MARGIN
    cols, rows = int(round(2 * half_x / res)), int(round(2 * half_y / res))
    x0, y0 = -half_x, -half_y
    xs = x0 + (np.arange(cols, dtype=np.float32) + 0.5) * res
    ys = y0 + (np.arange(rows, dtype=np.float32) + 0.5) * res

    # Mowing stripes across the field, 18 along its length, with soft edges.
    stripe_w = spec.length / 18
    phase = np.abs(((xs + spec.length / 2) / stripe_w) % 2.0 - 1.0)  # triangle wave in [0, 1]
    stripe = np.clip((phase - 0.5) * 20, -1, 1)
    rng = np.random.default_rng(7)
    noise = np.zeros((rows, cols), np.float32)
    for scale, weight in ((64, 0.45), (16, 0.3), (4, 0.15), (1, 0.1)):
        small = rng.standard_normal((max(2, rows // scale), max(2, cols // scale))).astype(np.float32)
        noise += weight * cv2.resize(small, (cols, rows), interpolation=cv2.INTER_CUBIC)
    noise /= 3 * noise.std()
    sw = STRIPE_WEIGHTS[variant]
    shade = np.clip(128 + 127 * (sw * stripe[None, :] + (1 - sw) * noise), 0, 255).astype(np.uint8)

    lines = np.zeros((rows, cols), np.uint8)
    shift = 3

    def tex(x: float, y: float) -> tuple[int, int]:
        return int(round(((x - x0) / res - 0.5) * (1 << shift))), int(round(((y - y0) / res - 0.5) * (1 << shift)))

    thickness = max(1, int(round(spec.line_width / res)))
    for a, b in field_lines(spec):
        cv2.line(lines, tex(*a), tex(*b), 255, thickness, cv2.LINE_AA, shift)
    radius = (spec.centre_circle_diameter / 2 - spec.line_width / 2) / res
    cv2.circle(lines, tex(0.0, 0.0), int(round(radius * (1 << shift))), 255, thickness, cv2.LINE_AA, shift)

    carpet = np.zeros((rows, cols), np.uint8)
    inside_x = np.abs(xs) <= spec.length / 2 + spec.border
    inside_y = np.abs(ys) <= spec.width / 2 + spec.border
    carpet[np.ix_(inside_y, inside_x)] = 255
    lines[carpet == 0] = 0
    grass = (carpet.astype(np.uint16) * (255 - lines) // 255).astype(np.uint8)
    shaded = (shade.astype(np.uint16) * grass // 255).astype(np.uint8)
    return FieldTexture(np.ascontiguousarray(np.stack([shaded, grass, lines, grass + lines], axis=2)), x0, y0, res)
