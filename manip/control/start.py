"""The default start where a scene gives none (docs/results.md, The start): a zigzag laid along the route
from the base (`route_zigzag`), or a fold of the arm at its base.

The controller asks for it in each field it runs in (a fold starts at the field's descent
direction at the base), the random-field generator writes it into its files, and the loader
compares nothing with it: a scene's own `arm.initial` that crosses itself is refused.
"""

from __future__ import annotations

import math

import numpy as np

from manip.kernels import control as control_kernels
from manip.kernels import start as start_kernels
from manip.kernels.grid import free_nodes_batch, grid_distances, grid_distances_batch
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import Scene

FOLDS = {
    "across": (0.97, 0.9, 0.75, 0.5, 0.3, 0.99, 0.995, 0.998),
    "along": (0.3, 0.5, 0.2, 0.8),
    "sawtooth": (0.3, -0.3, 0.5, -0.5, 0.2, -0.2, 0.8, -0.8),
}
"""Start shapes and the openings tried, in order (`default_start`)."""

SHAPES = ("route", *FOLDS)
"""the starts `ControlSettings.start` may name: the route zigzag, then the folds"""

ROUTE_GAPS = (2.0, 1.0, 0.6)
"""the route zigzag's gaps from everything, in multiples of the largest margin, roomiest first"""

ROUTE_ADVANCE = math.radians(10.0)
"""each link of the route zigzag goes at least sin(this) x its length nearer the goal"""

ROUTE_ANGLES = 720
"""the directions a link of the route zigzag is chosen from (equal steps of the circle)"""


def free_nodes(scene: Scene) -> np.ndarray:
    """The scene's free grid nodes (nx, ny) as kernels/grid.py `_free_nodes` defines them."""
    return free_nodes_batch(SceneBatch([scene], "cpu"))[0]


def route_distances(scene: Scene, free: np.ndarray | None = None) -> np.ndarray:
    """Distance [units] from the goal along the scene's free grid nodes (`free`, else
    `free_nodes(scene)`) to every node (nx, ny), 4-connected steps of one grid spacing
    (kernels/grid.py); inf where no path."""
    steps = grid_distances(free_nodes(scene) if free is None else free, scene.node(scene.goal))
    return np.where(steps < 0, np.inf, steps * scene.grid_spacing)


def lay_zigzag(
    scene: Scene, along, keep=None, gaps=ROUTE_GAPS, angles: int = ROUTE_ANGLES
) -> np.ndarray | None:
    """An arm laid link by link from the base along a route, storing its length in a zigzag:
    absolute link angles (nlink,), or None where no arm is laid.

    `along(points)` is how far along the route points (..., 2) lie (larger nearer the goal;
    -inf where unknown). Each link takes, of `angles` directions, the one whose far joint goes
    least far along while going at least l sin(10 degrees) (`ROUTE_ADVANCE`) further than the
    link's own joint, within `keep(q, gap)` (a mask over the far joints q, where given), keeping
    a gap g from the envelope, every ellipse (grown by g), every wall and every earlier link but
    its neighbour (exact segment distances), its turn from the link before 2 x the self-contact
    fold limit from folded; ties go to the first direction. g is `gaps` times the largest
    margin, the roomiest that lays every link. No two links touch."""
    theta = np.arange(angles) * (2.0 * math.pi / angles)
    heading = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    room = math.pi - 2.0 * control_kernels.FOLD_LIMIT
    for factor in gaps:
        gap = factor * scene.margin[1]
        out: list[float] = []
        joints = [np.asarray(scene.base, float)]
        while len(out) < scene.nlink:
            length = float(scene.link_length[len(out)])
            p = joints[-1]
            q = p + heading * length
            far = along(q)
            ok = np.isfinite(far) & (far >= along(p) + length * math.sin(ROUTE_ADVANCE))
            if keep is not None:
                ok &= keep(q, gap)
            if out:
                ok &= np.abs(geometry.wrap_turn(theta - out[-1])) < room
            pick = np.flatnonzero(ok)
            order = pick[np.argsort(far[pick], kind="stable")]  # least far first, then by angle
            link = scene.replace(base=p, link_length=np.array([length]))
            near = np.zeros((0, 2, 2))
            if len(joints) > 2:  # every earlier link but the last, those within reach of p
                ends = np.stack([np.array(joints[:-2]), np.array(joints[1:-1])], axis=1)
                reach = geometry.point_segment_distance(p, ends[:, 0], ends[:, 1])
                near = ends[reach <= length + gap]
            best = None
            for lo in range(0, len(order), 64):  # test the least far first; most links take one
                tried = order[lo : lo + 64]
                clear = geometry.chains_clear(link, theta[tried, None], gap=gap)
                if len(near):  # the earlier links that a link from p could come within gap of
                    apart = geometry.segment_distance(p, q[tried, None], near[:, 0], near[:, 1]) > gap
                    clear &= apart.all(axis=-1)
                if clear.any():
                    best = int(tried[np.argmax(clear)])
                    break
            if best is None:
                break
            out.append(float(theta[best]))
            joints.append(q[best])
        if len(out) == scene.nlink:
            return np.array(out)
    return None


def route_zigzag(
    scene: Scene, free: np.ndarray | None = None, steps: np.ndarray | None = None
) -> np.ndarray | None:
    """The default method's start: the arm laid along the grid route from the base
    (`lay_zigzag`'s rule, how far along = minus the distance to the goal, `route_distances`, at
    the nearest grid node as `Scene.node` picks it, clamped to the interior nodes). In open
    space that is a zigzag across the route; round an obstacle it follows the route;
    straightening it releases the stored length. Laid by kernels/start.py, the same angles bit
    for bit as `lay_zigzag(scene, route_along(scene))` (tests/test_start.py). `free`: the
    scene's free nodes, `steps`: its grid steps to the goal (`kernels.grid.grid_distances`),
    where already made."""
    if steps is None and free is not None:
        steps = grid_distances(free, scene.node(scene.goal))
    return route_zigzags([scene], None if steps is None else [steps])[0]


def route_zigzags(scenes, steps=None) -> list:
    """`route_zigzag` of many scenes, each step in one launch; steps[s]: scene s's grid steps to
    the goal where already made."""
    if not scenes:
        return []
    batch = SceneBatch(scenes, "cpu")
    if steps is None:
        steps = grid_distances_batch(free_nodes_batch(batch), [sc.node(sc.goal) for sc in scenes])
    gaps = [[factor * sc.margin[1] for factor in ROUTE_GAPS] for sc in scenes]
    room = math.pi - 2.0 * control_kernels.FOLD_LIMIT
    laid = start_kernels.lay_route_zigzag_batch(batch, steps, gaps, ROUTE_ADVANCE, room, ROUTE_ANGLES)
    theta = np.arange(ROUTE_ANGLES) * (2.0 * math.pi / ROUTE_ANGLES)
    return [None if k is None else theta[k] for k in laid]


def route_along(scene: Scene, free: np.ndarray | None = None):
    """How far along the grid route points (..., 2) lie: minus `route_distances` at the nearest
    interior grid node (-inf where no route); `lay_zigzag`'s `along` for the route zigzag."""
    dist = route_distances(scene, free)
    nx, ny = dist.shape
    h = scene.grid_spacing

    def along(points):
        ij = np.floor(np.asarray(points, float) / h + 0.5).astype(int)
        return -dist[np.clip(ij[..., 0], 1, nx - 2), np.clip(ij[..., 1], 1, ny - 2)]

    return along


def _fold(nlink: int, psi, shape: str, opening: float, link_length: np.ndarray) -> np.ndarray:
    """Absolute angles of a folded arm along direction psi (see `default_start`): (nlink,), or
    (..., nlink) for an array of directions (each row the same numbers as its scalar's)."""
    psi = np.asarray(psi, float)[..., None]
    k = np.arange(nlink)
    if shape == "along":
        alt = np.where(k % 4 == 1, -1.0, 1.0)
        return np.where(k % 2 == 1, psi + math.pi + alt * opening, psi)
    if shape == "sawtooth":  # every odd link back to the same side: the fold drifts sideways
        return np.where(k % 2 == 1, psi + math.pi + opening, psi)
    # across: joints alternate between the lines at +a and -a beside the line through the base
    # along psi, a = opening * l_0 / 2; link 0 reaches +a, every later link crosses over.
    a = 0.5 * opening * link_length[0]
    first = math.asin(min(1.0, a / link_length[0]))
    out = np.empty(psi.shape[:-1] + (nlink,))
    out[..., 0] = psi[..., 0] - first
    for i in range(1, nlink):
        gam = math.asin(min(1.0, 2 * a / link_length[i]))
        out[..., i] = psi[..., 0] + gam if i % 2 == 1 else psi[..., 0] - gam
    return out


_APART = ("across", "sawtooth")
"""the folds whose links keep apart from each other"""


def fold_candidates(scene: Scene, descent: np.ndarray | None = None, shape: str = "along"):
    """`default_start`'s folds in the order it tries them: absolute angles (ncandidate, nlink)
    and whether each is a fold whose links keep apart (ncandidate,)."""
    psi0 = math.atan2(descent[1], descent[0]) if descent is not None and np.any(descent) else math.pi / 2
    shapes = [shape] + [f for f in FOLDS if f != shape and (shape not in _APART or f in _APART)]
    turns = [(turn, sign) for turn in range(13) for sign in ((1, -1) if 0 < turn < 12 else (1,))]
    psis = np.array([psi0 + sign * turn * math.pi / 12 for turn, sign in turns])
    angles, apart = [], []
    for fold in shapes:
        block = np.stack([_fold(scene.nlink, psis, fold, o, scene.link_length) for o in FOLDS[fold]], axis=1)
        angles.append(block.reshape(-1, scene.nlink))  # direction by direction, each opening in turn
        apart += [fold in _APART] * len(block.reshape(-1, scene.nlink))
    return np.concatenate(angles), np.array(apart)


def default_start(scene: Scene, descent: np.ndarray | None = None, shape: str = "along") -> np.ndarray:
    """The controller's start where a scene gives none (docs/results.md, The start).

    "route" (the default method's): the route zigzag (`route_zigzag`); where none is laid, the
    "across" fold below. Otherwise a fold at the base along a direction psi, which starts at
    the field's descent direction at the base and turns away from it in 15-degree steps:
    - "along" (the ControlSettings default: paper and settle): an accordion, link 0 along psi,
      odd links back along psi + pi -/+ alpha (alternating, so the fold does not drift
      sideways), alpha 0.3, 0.5, 0.2, 0.8 rad; it crosses itself;
    - "across" (the default method's): a zigzag across psi whose joints alternate between two
      lines beside the base's line, a = opening * l / 2 either side;
    - "sawtooth": link 0 along psi, every odd link back to the same side (the fold drifts
      sideways).
    The first fold whose links keep a gap of twice the largest margin from every obstacle,
    wall and the envelope is taken (the asked-for shape first, then the other shapes: for
    "across" and "sawtooth" only the other of those two);
    failing that, the first that touches nothing. "across" and "sawtooth" folds never cross
    themselves: their non-neighbouring links keep that gap from each other too (where they
    touch nothing, more than none) and neighbours keep twice the self-contact fold limit from
    folded. The candidates are `fold_candidates`; kernels/start.py `first_fold` tests them in
    one launch, exactly as `fold_search` does (tests/test_start.py).
    """
    start = default_starts([scene], [descent], shape)[0]
    if start is None:
        raise no_start(scene)
    return start


def no_start(scene: Scene) -> StartError:
    """The error of a scene that gives no start where no default one touches nothing."""
    return StartError(f"{scene.source}: arm.initial: no collision-free default start; give one")


def default_starts(scenes, descents, shape: str = "along") -> list:
    """`default_start` of many scenes, each search in one launch for them all (the route
    zigzags, then the folds of the scenes left); None where a scene has none."""
    out: list = [None] * len(scenes)
    if not scenes:
        return out
    if shape == "route":
        out = route_zigzags(scenes)
        shape = "across"
    todo = [k for k in range(len(scenes)) if out[k] is None]
    if not todo:
        return out
    angles, apart, room = [], [], []
    for k in todo:
        a, keep = fold_candidates(scenes[k], descents[k], shape)
        turn = geometry.wrap_turn(a[:, 1:] - a[:, :-1])
        angles.append(a)
        apart.append(keep)
        room.append(np.pi - np.abs(turn).max(axis=-1, initial=0.0))
    left = [scenes[k] for k in todo]
    picks = start_kernels.search_folds_batch(
        SceneBatch(left, "cpu"), angles, apart, room, [2.0 * sc.margin[1] for sc in left],
        2.0 * control_kernels.FOLD_LIMIT,
    )  # fmt: skip
    for k, a, (roomy, clear) in zip(todo, angles, picks, strict=True):
        pick = roomy if roomy >= 0 else clear
        out[k] = a[pick] if pick >= 0 else None
    return out


def fold_search(scene: Scene, descent: np.ndarray | None = None, shape: str = "along") -> np.ndarray | None:
    """`default_start`'s fold, found in NumPy by `manip.scene.geometry` (the reference its kernel is
    tested against): the first roomy candidate, else the first clear one, else None."""
    angles, apart = fold_candidates(scene, descent, shape)
    m = 2.0 * scene.margin[1]
    clear = geometry.chains_clear(scene, angles)
    roomy = clear & geometry.chains_clear(scene, angles, gap=m)
    tested = np.flatnonzero(apart & clear)  # only clear folds need their links apart
    if len(tested):
        gap, fold_room = geometry.chain_gaps(scene.base, scene.link_length, angles[tested])
        folds_ok = fold_room > 2.0 * control_kernels.FOLD_LIMIT
        clear[tested] = (gap > 0.0) & folds_ok
        roomy[tested] &= (gap > m) & folds_ok
    for found in (roomy, clear):
        if found.any():
            return angles[np.flatnonzero(found)[0]]
    return None


def fold_shape(angles: np.ndarray) -> str:
    """Which of `FOLDS` a configuration is laid as (absolute link angles): "sawtooth" where the
    even links share one heading and the odd links another, "across" where the links after the
    first alternate between two headings either side of one line (the first between them),
    "along" where the odd links alternate either side of the way back, else "other"."""
    a = np.asarray(angles, float)
    if len(a) < 3:
        return "other"

    def same(x):
        return bool(np.all(np.abs(geometry.wrap_turn(x - x[0])) < 1e-9))

    if same(a[0::2]) and same(a[1::2]):
        return "sawtooth"
    if same(a[1::2]) and same(a[2::2]):
        return "across"
    if same(a[0::2]) and len(a) >= 4 and same(a[1::4]) and same(a[3::4]):
        return "along"
    return "other"


def start_shape(scene: Scene) -> str:
    """How a scene's own start (`arm.initial`) is laid: "route" where it is the route zigzag,
    else its `fold_shape`; "none" where the scene gives none."""
    if scene.initial is None:
        return "none"
    laid = route_zigzag(scene)
    if laid is not None and np.array_equal(laid, scene.initial):
        return "route"
    return fold_shape(scene.initial)


class StartError(ValueError):
    """No usable start configuration (a scene problem: exit 2 in the CLI)."""
