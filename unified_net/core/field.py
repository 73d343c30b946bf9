"""The RoboCup humanoid field model: league dimensions and the field markings.

In: a league name ("kid": 9 x 6 m field, "adult": 14 x 9 m) as a key of LEAGUES, or its
FieldSpec. Out: the FieldSpec (metres, from the league rules) and field_lines(spec): the
markings except the centre circle as line segments (centre lines of the painted lines, world
metres on the floor; the circle, centre_circle_diameter across the origin, is the callers' to draw).

World frame: metres, origin at the centre mark, x along the field towards a goal, y to the
left, z up.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FieldSpec:
    """Field dimensions in metres from the RoboCup humanoid league rules (letters as in the
    rules' field drawing). Lengths of rectangles are to the outer edges of their lines."""

    name: str
    length: float  # A
    width: float  # B
    goal_depth: float  # C
    goal_width: float  # D, between the inner edges of the posts
    goal_area_length: float  # E
    goal_area_width: float  # F
    penalty_mark_distance: float  # G, from the goal line
    centre_circle_diameter: float  # H
    border: float  # I, carpet beyond the outer lines
    penalty_area_length: float  # J
    penalty_area_width: float  # K
    goal_height: float
    post_diameter: float
    ball_diameter: float
    robot_height: tuple[float, float]
    camera_height: tuple[float, float]
    line_width: float = 0.05


LEAGUES = {
    "kid": FieldSpec("kid", 9.0, 6.0, 0.6, 2.6, 1.0, 3.0, 1.5, 1.5, 1.0, 2.0, 5.0, 1.2, 0.10, 0.15, (0.40, 0.95), (0.35, 0.90)),
    "adult": FieldSpec("adult", 14.0, 9.0, 0.6, 2.6, 1.0, 4.0, 2.1, 3.0, 1.0, 3.0, 6.0, 1.8, 0.12, 0.21, (1.20, 1.80), (1.00, 1.65)),
}



def field_lines(spec: FieldSpec) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Line segments (centre lines, world metres) of the markings except the centre circle."""
    half_l, half_w, lw = spec.length / 2, spec.width / 2, spec.line_width / 2
    xo, yo = half_l - lw, half_w - lw
    segs = [((-xo, -yo), (xo, -yo)), ((xo, -yo), (xo, yo)), ((xo, yo), (-xo, yo)), ((-xo, yo), (-xo, -yo)), ((0.0, -yo), (0.0, yo))]
    for sign in (-1.0, 1.0):
        for depth, width in ((spec.goal_area_length, spec.goal_area_width), (spec.penalty_area_length, spec.penalty_area_width)):
            x_in = sign * (half_l - depth + lw)
            y = width / 2 - lw
            segs += [((sign * xo, -y), (x_in, -y)), ((x_in, -y), (x_in, y)), ((x_in, y), (sign * xo, y))]
        px = sign * (half_l - spec.penalty_mark_distance)
        segs += [((px - 0.05, 0.0), (px + 0.05, 0.0)), ((px, -0.05), (px, 0.05))]
    segs.append(((-0.05, 0.0), (0.05, 0.0)))  # centre mark across the halfway line
    return segs
