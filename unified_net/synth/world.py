"""The hall around the field: look of carpet and floor, walls, lighting, camera response, people, clutter.

In: a numpy Generator and a league name. Out: a World: colours BGR 0-255 before white balance,
room half length / half width / wall height in metres, wall texture (rows, cols, 3) float32,
light direction (3,) unit vector, white balance gain (3,), people (Humanoids) and clutter
(Solids) between the carpet and the walls; World.goals: the goal solids in its goal colour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import cv2
import numpy as np

from unified_net.core.field import FieldSpec
from unified_net.synth.field import STRIPE_WEIGHTS, league_spec
from unified_net.synth.objects import Humanoid, Solid, box_solids, goal_solids, rot_z, sample_person_look, sample_pose


@dataclass
class World:
    """Everything that stays fixed while a match is recorded: field, hall, lighting,
    appearance, people and clutter. Colours BGR 0-255 before white balance."""

    spec: FieldSpec
    grass: np.ndarray
    line: np.ndarray
    floor: np.ndarray
    texture_variant: int  # index into STRIPE_WEIGHTS
    grass_contrast: float  # relative brightness swing of the grass shade
    room: tuple[float, float, float]  # half length, half width, wall height (m)
    wall_texture: np.ndarray  # (rows, cols, 3) float32: columns along the perimeter, row 0 at the ceiling
    light_dir: np.ndarray  # unit vector the light travels along (z < 0)
    ambient: float
    diffuse: float
    shadow: float
    gain: np.ndarray  # (3,) white balance times exposure
    vignette: float
    noise_std: float
    goal_colour: np.ndarray
    net_colour: np.ndarray
    people: list[Humanoid] = field(default_factory=list)
    clutter: list[Solid] = field(default_factory=list)

    def __post_init__(self) -> None:
        # Plain floats and float32 colours keep the per-pixel arithmetic in float32.
        for name in ("grass_contrast", "ambient", "diffuse", "shadow", "vignette", "noise_std"):
            setattr(self, name, float(getattr(self, name)))
        self.room = tuple(float(v) for v in self.room)
        for name in ("grass", "line", "floor", "gain", "goal_colour", "net_colour"):
            setattr(self, name, np.asarray(getattr(self, name), np.float32))

    @cached_property
    def goals(self) -> tuple[list["Solid"], list["Solid"], np.ndarray]:
        return goal_solids(self)


def _wall_texture(rng: np.random.Generator, perimeter: float, wall_h: float) -> np.ndarray:
    """A hall wall unrolled along the perimeter (5 cm per texel): base paint, a darker
    audience band at the bottom, banners, doors and windows, ceiling in the top rows."""
    cols, rows = max(64, int(perimeter / 0.05)), max(16, int(wall_h / 0.05))
    base = rng.uniform(70, 210) * rng.uniform(0.8, 1.2, 3)
    band = int(rows * rng.uniform(0.1, 0.35))
    tex = np.empty((rows, cols, 3), np.float32)
    # Paint row-wise (numpy broadcasts a 3-vector slowly) and only above the band.
    tex[:rows - band].reshape(rows - band, -1)[:] = np.tile(base.astype(np.float32), cols)
    cv2.resize(rng.uniform(20, 200, (2, max(2, cols // 8), 3)).astype(np.float32), (cols, band), dst=tex[rows - band:], interpolation=cv2.INTER_NEAREST)
    for _ in range(int(rng.integers(6, 20))):
        w, h = int(rng.integers(10, 120)), int(rng.integers(4, max(5, rows // 2)))
        x, y = int(rng.integers(0, cols)), int(rng.integers(0, max(1, rows - h)))
        colour = rng.uniform(30, 255, 3) if rng.random() < 0.7 else np.full(3, rng.uniform(200, 255))
        cv2.rectangle(tex, (x, y), (x + w, y + h), colour.tolist(), -1)
    tex[:2] = rng.uniform(20, 90)
    return tex


def sample_world(rng: np.random.Generator, league: str = "kid") -> World:
    """Random hall, field look and lighting; people and clutter between carpet and walls."""
    spec = league_spec(league)
    u = rng.uniform
    grass = np.array([u(20, 70), u(95, 175), u(15, 75)])
    carpet_x, carpet_y = spec.length / 2 + spec.border, spec.width / 2 + spec.border
    room = (carpet_x + u(1.0, 5.0), carpet_y + u(1.0, 5.0), u(3.0, 8.0))
    elevation, azimuth = u(math.radians(35), math.radians(88)), u(-math.pi, math.pi)
    light = -np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    world = World(
        spec=spec, grass=grass, line=np.full(3, u(205, 250)) * u(0.95, 1.05, 3), floor=u(50, 170) * u(0.8, 1.2, 3),
        texture_variant=int(rng.integers(len(STRIPE_WEIGHTS))), grass_contrast=u(0.1, 0.45), room=room,
        wall_texture=_wall_texture(rng, 4 * (room[0] + room[1]), room[2]), light_dir=light,
        ambient=u(0.5, 0.75), diffuse=u(0.25, 0.5), shadow=u(0.1, 0.45),
        gain=u(0.75, 1.25) * u(0.88, 1.12, 3), vignette=u(0.0, 0.35), noise_std=u(1.0, 5.0),
        goal_colour=np.full(3, u(215, 250)), net_colour=np.full(3, u(170, 235)),
    )
    for _ in range(int(rng.integers(2, 12))):
        x, y = _beyond_carpet(rng, spec, room, 0.3)
        pose = sample_pose(rng, "walking" if rng.random() < 0.4 else "standing")
        pose.shoulder_roll[:] = u(0.02, 0.15, 2)
        world.people.append(Humanoid(sample_person_look(rng), pose, x, y, u(-math.pi, math.pi)))
    centres, axes, halfs, colours = [], [], [], []
    for _ in range(int(rng.integers(2, 10))):  # boxes: position, size, heading, colour
        x, y = _beyond_carpet(rng, spec, room, 0.5)
        size = np.array([u(0.2, 1.6), u(0.2, 0.8), u(0.1, 1.0)])
        centres.append([x, y, size[2] / 2])
        axes.append(rot_z(u(0, math.pi)))
        halfs.append(size / 2)
        colours.append(u(20, 230, 3))
    world.clutter = box_solids(np.array(centres), np.array(axes), np.array(halfs), np.array(colours), [1] * len(centres))
    return world


def _beyond_carpet(rng: np.random.Generator, spec: FieldSpec, room: tuple[float, float, float], wall_gap: float) -> tuple[float, float]:
    """A floor point between the carpet edge and the walls."""
    cx, cy = spec.length / 2 + spec.border, spec.width / 2 + spec.border
    while True:
        x, y = rng.uniform(-room[0] + wall_gap, room[0] - wall_gap), rng.uniform(-room[1] + wall_gap, room[1] - wall_gap)
        if abs(x) > cx + 0.2 or abs(y) > cy + 0.2:
            return x, y
