"""The RoboCup humanoid field model: league dimensions and the field markings.

In: a league name ("kid": 9 x 6 m field, "adult": 14 x 9 m) as a key of LEAGUES, or its
FieldSpec. Out: the FieldSpec (metres, from the league rules), field_lines(spec): the
markings except the centre circle as line segments (centre lines of the painted lines, world
metres on the floor; the circle, centre_circle_diameter across the origin, is the callers' to draw),
and field_marks(spec): the point features (L corners, T junctions, X crossings) where they lie.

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


MARK_KINDS = ("L", "T", "X")  # line corners, line junctions, crossings (penalty and centre marks, the circle on the halfway line)


def field_marks(spec: FieldSpec) -> list[tuple[str, tuple[float, float]]]:
    """The field's point features as (kind, (x, y) world metres on the floor), kinds MARK_KINDS:
    L the outer corners and the inner corners of the goal and penalty areas; T where the halfway
    line and the areas' side lines meet an outer line; X the penalty marks, the centre mark and
    where the centre circle crosses the halfway line. At the centre lines of the painted lines."""
    half_l, half_w, lw = spec.length / 2, spec.width / 2, spec.line_width / 2
    xo, yo = half_l - lw, half_w - lw
    marks: list[tuple[str, tuple[float, float]]] = [("L", (sx * xo, sy * yo)) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    marks += [("T", (0.0, sy * yo)) for sy in (-1.0, 1.0)]
    for sx in (-1.0, 1.0):
        for depth, width in ((spec.goal_area_length, spec.goal_area_width), (spec.penalty_area_length, spec.penalty_area_width)):
            x_in, y = sx * (half_l - depth + lw), width / 2 - lw
            marks += [("L", (x_in, sy * y)) for sy in (-1.0, 1.0)] + [("T", (sx * xo, sy * y)) for sy in (-1.0, 1.0)]
        marks.append(("X", (sx * (half_l - spec.penalty_mark_distance), 0.0)))
    r = spec.centre_circle_diameter / 2 - lw
    marks += [("X", (0.0, 0.0)), ("X", (0.0, r)), ("X", (0.0, -r))]
    return marks
