"""The hairpin benchmark (paper §4.2, Fig. 13; docs/hairpin.md): its scene for any corridor
width and link length, its progress along the route, and its zigzag and retracted starts.
Written as TOML and read back through the scene loader, as every generator's scene is."""

from __future__ import annotations

import math
from collections.abc import Sequence

from manip import fmath
from manip.control.start import lay_zigzag
from manip.scene.files import Scene, parse_scene
from manip.scene.generate import toml_number, toml_point

HAIRPIN_STARTS = ("default", "zigzag", "zigzag-bay", "zigzag-left", "retracted")
"""the hairpin's starts: "default" writes none (the default method lays the route zigzag);
"zigzag" writes `hairpin_zigzag`'s (reach "route"), "zigzag-bay" and "zigzag-left" the same kept
out of the right corridor or left of the divider (reach "bay", "left"); "retracted" writes
`hairpin_retracted`'s (out of the right corridor, with backward links)"""

RETRACT_TIP = (0.5, 5.6)
"""where `hairpin_retracted` pulls the tip back to, in corridor widths: the left corridor's
middle, 0.4 w below the divider's top"""


def hairpin_toml(
    width: float = 50.0, link_length: float = 35.0, start: str = "default", rail: bool = False
) -> str:
    """The hairpin at corridor `width`, its arm ceil(750 s / L) links of `link_length` L.

    At width 50: envelope 100 x 350, a zero-thickness divider from (50, 0) to (50, 300),
    so two corridors of width 50 joined by a 100 x 50 bay at the top; base (25, 10) at the
    bottom of the left corridor, goal (75, 25) at the bottom of the right one. Every length
    scales by s = width / 50. Field and control settings are Example 1's (paper §3).
    `start` (`HAIRPIN_STARTS`): the zigzags write `hairpin_zigzag`'s start as `arm.initial`,
    "retracted" `hairpin_retracted`'s (ValueError where it cannot be built). `rail`: the base
    on a rail behind its place (docs/rail.md): the rail runs straight down from (25 s, 10 s) for
    the arm's length, the base starts at its far end with the whole arm on it (behind the
    envelope), and slides up to (25 s, 10 s) at most (start "default" only).
    """
    if start not in HAIRPIN_STARTS:
        raise ValueError(f"hairpin start must be one of {', '.join(HAIRPIN_STARTS)}, got {start!r}")
    if not (width > 0 and math.isfinite(width)):
        raise ValueError(f"hairpin width must be positive and finite, got {width}")
    if not (link_length > 0 and math.isfinite(link_length)):
        raise ValueError(f"hairpin link length must be positive and finite, got {link_length}")
    s = width / 50.0
    nlink = math.ceil(750.0 * s / link_length - 1e-9)
    links = ", ".join([toml_number(link_length)] * nlink)
    initial = ""
    if start == "retracted":
        angles = hairpin_retracted(width, link_length)
        if angles is None:
            raise ValueError(f"no retracted start: hairpin of width {width:g}, links of {link_length:g}")
        initial = f"initial = [{', '.join(toml_number(a) for a in angles)}]\n"
    elif start != "default":
        angles = hairpin_zigzag(width, link_length, reach={"zigzag": "route"}.get(start, start[7:]))
        if angles is None:
            raise ValueError(f"no zigzag start for the hairpin of width {width:g}, links of {link_length:g}")
        initial = f"initial = [{', '.join(toml_number(a) for a in angles)}]\n"
    tag = "" if start == "default" else f"_{start}"
    base = toml_point((25 * s, 10 * s))
    if rail:
        if start != "default":
            raise ValueError("a hairpin with a rail starts straight along it: start must be 'default'")
        behind = toml_point((25 * s, 10 * s - nlink * link_length))
        base = f"{behind}\nrail = [{behind}, {toml_point((25 * s, 10 * s))}]"
        tag += "_rail"
    return f"""name = "hairpin_w{width:g}_l{link_length:g}{tag}"
note = "Hairpin benchmark (paper §4.2, Fig. 13): width {width:g}, {nlink} links of {link_length:g}"

[envelope]
size = {toml_point((100 * s, 350 * s))}

[arm]
base = {base}
links = [{links}]
{initial}
[goal]
position = {toml_point((75 * s, 25 * s))}

[[wall]]
points = [{toml_point((50 * s, 0.0))}, {toml_point((50 * s, 300 * s))}]

[field]
grid = 100
iterations = 7

[control]
step = 0.005
margin = [1.5, 2.5]
control_points = 14
"""


def hairpin(
    width: float = 50.0, link_length: float = 35.0, start: str = "default", rail: bool = False
) -> Scene:
    """The hairpin as a validated Scene (see `hairpin_toml`)."""
    text = hairpin_toml(width, link_length, start, rail)
    tag = ("" if start == "default" else f" start={start}") + (" rail" if rail else "")
    return parse_scene(text, f"<hairpin width={width:g} link={link_length:g}{tag}>", "hairpin")


def hairpin_progress(width: float, points):
    """How far along the hairpin's route points (..., 2) lie: the height y in the left corridor
    (below the divider's top, x < w); 6w + (pi - phi) w / 2 above the top, phi the angle of the
    point about the divider's top (pi on its left, 0 on its right); 6w + pi w / 2 + (6w - y) in
    the right corridor. Continuous everywhere off the divider."""
    import numpy as np

    p = np.asarray(points, float)
    x, y = p[..., 0], p[..., 1]
    top = 6.0 * width
    phi = fmath.arctan2(np.maximum(y - top, 0.0), x - width)
    bend = top + (np.pi - phi) * width / 2.0
    return np.where(y >= top, bend, np.where(x < width, y, top + np.pi * width / 2.0 + (top - y)))


def hairpin_zigzag(
    width: float, link_length: float, gaps: Sequence[float] = (2.0, 1.0, 0.6), reach: str = "route"
):
    """A start for the hairpin (`hairpin`) that stores the arm's length without a backward
    link: absolute link angles (nlink,), or None where none is found.

    `manip.control.start.lay_zigzag` along the hairpin's route (`hairpin_progress`): link by link from
    the base, the direction whose far joint goes least far along while going at least L sin 10
    degrees further, keeping a gap g from the envelope, the divider and every earlier link but
    its neighbour. Up the left corridor that is a zigzag, each link tilted across the corridor
    as far as the gap allows (joints alternately g from either wall); links that do not fit
    below the bay's top go on round the bend the same way and down the right corridor (`reach`
    "route"). With `reach` "bay" every joint right of the divider's line stays g above the
    divider's top (the left corridor and the bay), with "left" g left of that line (the left
    corridor and the bay's left square); there the start exists only where the whole arm fits.
    g is `gaps` times the largest margin, the roomiest that lays every link; no two links touch
    (the loader checks `arm.initial`)."""
    if reach not in ("route", "bay", "left"):
        raise ValueError(f"reach must be route, bay or left, got {reach!r}")

    def keep(q, gap):
        if reach == "left":
            return q[:, 0] <= width - gap
        if reach == "bay":
            return (q[:, 0] <= width - gap) | (q[:, 1] >= 6.0 * width + gap)
        return True

    return lay_zigzag(hairpin(width, link_length), lambda pts: hairpin_progress(width, pts), keep, gaps)


def hairpin_retracted(width: float, link_length: float):
    """A start for the hairpin kept out of the right corridor that holds some of the arm's length
    in backward links: absolute link angles (nlink,), or None.

    The arm is laid in a goal configuration (the planner's first, at its roomiest gap:
    `manip.planners.plan.goal_configurations`) and the default method, with the goal moved to
    `RETRACT_TIP` (the left corridor's middle, 0.4 w below the divider's top), pulls the tip back;
    its last state is the start where every joint right of the divider's line lies more than
    m_min above the divider's top (the left corridor and the bay), else None. Every state of that
    run is checked by the exact verifier, links kept apart, as in every run; whether the goal
    moved to is reached does not matter, only where the arm ends. The run from this start to the
    true goal is a separate run of whatever method is asked (it is not the retraction reversed)."""
    import numpy as np

    from manip.method.methods import solve
    from manip.planners.plan import PlanSettings, goal_configurations
    from manip.scene import geometry

    scene = hairpin(width, link_length)
    laid = next(goal_configurations(scene, PlanSettings()), None)
    if laid is None:
        return None
    tip = np.array(RETRACT_TIP) * width
    back = scene.replace(goal=tip, initial=np.asarray(laid[0], float))
    result = solve([back], "default", keep=True).results[0]
    if result.collided or result.self_collided:
        return None
    angles = np.asarray(result.angles[-1], float)
    joints = geometry.chain_joints(scene.base, scene.link_length, angles)
    kept = (joints[:, 0] < width) | (joints[:, 1] > 6.0 * width + scene.margin[0])
    return angles if kept.all() else None


def hairpin_lengths(width: float, step: float = 5.0) -> list[float]:
    """The hairpin sweep's link lengths at this width: step, 2 step, ..., up to 2 width (the
    geometric limit of one horizontal link in the bay, docs/hairpin.md)."""
    return [step * k for k in range(1, int(2 * width / step) + 1)]
