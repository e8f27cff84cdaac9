"""The shape planner: motions of the whole arm through a small family of shapes (stage `shape`).

Descent along the field moves the tip toward the goal. Where the only way out goes first away
from the goal (OMPL's horn: the arm coiled in a channel whose one useful exit is back past the
base), no descent finds it, and a tree search over every joint rarely does. This planner moves
the arm through shapes of three parameters instead:

- a shape (psi, amp, kappa) is a zigzag of amplitude `amp` laid on a circular arc that leaves
  the base at heading psi with curvature kappa (`lay`): joint 0 is the base, joint k >= 1 lies
  at the normal offset +amp (k odd) or -amp (k even) from the arc, each at the arc position
  where its link's length puts it (a closed form, so unequal links fit as exactly as equal
  ones). amp 0 lays the links as chords of the arc; amp near half a link lays them nearly
  across it, a bundle whose length along the arc is a small share of the arm's;
- a path (`plan_shape`) goes, each leg a straight line in (psi, amp, kappa) laid at states
  no link turns more than `step` between: from the start to its fitted arc (`fit`: amp 0, by
  straight interpolation of the link angles), compress (amp up to `squeezes` x half the
  shortest link, on the fitted arc; a looser squeeze only where a tighter one touched as it
  compressed), rotate (psi and kappa to an arc whose chord ends at the goal, `goal_arcs`,
  either way round), extend (amp back to 0);
- every state and the states between (the run record's motion model: absolute angles
  interpolated linearly, `ShapeSettings.substeps` states an increment) are checked by the
  exact verifier (kernels/verify.py), obstacles, walls and the envelope as in every run and
  self-contact as a collision: a path with any touch is dropped at its first, a shared prefix
  checked once;
- the first clear path is handed to the controller, which runs from its last state in the
  scene's own field to finish the approach (`finish`); the whole motion is one run.

Nothing here depends on a scene's name: a scene where no path of the family is clear (most
random fields: the start's fold does not open onto an arc, or the bundle meets an obstacle
as it turns) is given up after a few short checks (`ShapePlan.reason` says where).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from manip import fmath
from manip.scene.files import Scene


@dataclasses.dataclass(frozen=True)
class ShapeSettings:
    """How the shape planner searches. Every default is stated here and recorded with a run."""

    squeezes: tuple[float, ...] = (0.999, 0.99, 0.95)
    """zigzag amplitudes of the compressed bundle, in shares of half the shortest link, tried
    in this order: the next only where the last could not compress (its leg touched before it
    was done). A looser bundle is longer along its arc, so where a tighter one compressed and
    could not turn or open, a looser one is not tried."""
    substeps: int = 4
    """verifier states per increment (the end state and substeps - 1 between), as the controller's"""
    step: float = 0.0
    """largest turn of any link between two states [rad]; 0: the scene's own step"""
    max_states: int = 20_000
    """states per path at most; a longer path is not tried"""

    def __post_init__(self):
        problems = []
        if not self.squeezes or not all(isinstance(s, int | float) and 0 < s < 1 for s in self.squeezes):
            problems.append(f"squeezes must be numbers in (0, 1), got {self.squeezes!r}")
        problems += path_problems(self.substeps, self.step, self.max_states)
        if problems:
            raise ValueError("; ".join(problems))


def path_problems(substeps, step, max_states) -> list[str]:
    """What is wrong with a planner's path settings (its verifier sub-states an increment, its
    largest turn between states, its states at most): one line each, none where all is well."""
    problems = []
    if not isinstance(substeps, int) or substeps < 1:
        problems.append(f"substeps must be an integer >= 1, got {substeps!r}")
    if not (isinstance(step, int | float) and 0 <= step < 1):
        problems.append(f"step must be a number in [0, 1), got {step!r}")
    if not isinstance(max_states, int) or max_states < 2:
        problems.append(f"max_states must be an integer >= 2, got {max_states!r}")
    return problems


def _asin_over(x: np.ndarray) -> np.ndarray:
    """asin(x) / x, 1 at 0."""
    small = np.abs(x) < 1e-6
    safe = np.where(small, 1.0, x)
    return np.where(small, 1.0 + x * x / 6.0, fmath.arcsin(np.clip(safe, -1.0, 1.0)) / safe)


def lay(base, link_length, psi, amp, kappa) -> np.ndarray:
    """Absolute link angles (m, nlink) of the shapes (psi, amp, kappa), each of shape (m,)
    (the module docstring); nan rows where a shape does not fit its links (2 amp longer than a
    link, or an offset beyond the arc's centre). Angles in (-pi, pi]."""
    link_length = np.asarray(link_length, float)
    psi, amp, kappa = (np.atleast_1d(np.asarray(x, float)) for x in (psi, amp, kappa))
    m, n = len(psi), len(link_length)
    s = np.zeros(m)
    o = np.zeros(m)
    prev = np.broadcast_to(np.asarray(base, float), (m, 2))
    out = np.empty((m, n))
    bad = np.zeros(m, bool)
    for k in range(n):
        o1 = amp * (1.0 if k % 2 == 0 else -1.0)
        do = o1 - o
        rest = link_length[k] ** 2 - do * do
        g0, g1 = 1.0 - kappa * o, 1.0 - kappa * o1
        bad |= (rest < 0) | (g0 <= 0) | (g1 <= 0)
        root = np.sqrt(np.maximum(rest, 0.0))
        x = np.abs(kappa) * root / (2.0 * np.sqrt(np.maximum(g0 * g1, 1e-300)))
        bad |= x > 1.0
        s = s + root / np.sqrt(np.maximum(g0 * g1, 1e-300)) * _asin_over(x)
        half = 0.5 * kappa * s
        chord = s * np.sinc(half / np.pi)
        head = psi + half
        normal = psi + kappa * s
        point = (
            np.asarray(base, float)
            + chord[:, None] * np.stack([np.cos(head), np.sin(head)], axis=-1)
            + o1[:, None] * np.stack([-np.sin(normal), np.cos(normal)], axis=-1)
        )
        d = point - prev
        out[:, k] = fmath.arctan2(d[:, 1], d[:, 0])
        prev, o = point, o1
    out[bad] = np.nan
    return out


def _unwrap_to(angles: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """angles shifted by whole turns to lie within pi of ref."""
    return angles + 2.0 * np.pi * np.round((ref - angles) / (2.0 * np.pi))


def fit(scene: Scene, angles: np.ndarray) -> tuple[float, float, float]:
    """The arc (psi, 0, kappa) fitted to a configuration: the kappa whose chords (`lay`) turn
    from the first link to the last as much as the configuration's links do, psi its first
    link's heading less half that link's turn (exact for links laid as chords of one arc, as
    the horn's start)."""
    a = np.unwrap(np.asarray(angles, float))
    length = scene.link_length
    want = float(a[-1] - a[0])

    def turn(kappa):  # lay's turn from the first chord to the last: half turns at both ends
        half = fmath.arcsin(np.clip(0.5 * kappa * length, -1.0, 1.0))
        return float(2.0 * half.sum() - half[0] - half[-1])

    top = 2.0 / float(length.max())
    lo, hi = -top, top
    if not turn(lo) <= want <= turn(hi):
        kappa = lo if want < turn(lo) else hi
    else:
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if turn(mid) < want else (lo, mid)
        kappa = 0.5 * (lo + hi)
    return float(a[0] - math.asin(max(-1.0, min(1.0, 0.5 * kappa * length[0])))), 0.0, kappa


def goal_arcs(scene: Scene) -> list[tuple[float, float]]:
    """Arcs (psi, kappa) of the arm's length whose chord ends at the goal: the straight line
    toward the goal where the goal is the arm's length away or farther (within its tolerance),
    else the two arcs bending either way. Empty where the goal tolerance is beyond the arm's
    reach."""
    d = scene.goal - scene.base
    dist, length = float(np.hypot(*d)), float(scene.link_length.sum())
    heading = math.atan2(d[1], d[0])
    if dist - scene.goal_tolerance > length:
        return []
    if dist >= length * (1 - 1e-12):
        return [(heading, 0.0)]
    lo, hi = 0.0, 2.0 * math.pi / length  # chord 2 sin(k L / 2) / k falls from L to 0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if 2.0 * math.sin(0.5 * mid * length) / mid > dist:
            lo = mid
        else:
            hi = mid
    k = 0.5 * (lo + hi)
    return [(heading - 0.5 * k * length, k), (heading + 0.5 * k * length, -k)]


def _leg(scene: Scene, p0, p1, ref: np.ndarray, step: float, limit: int) -> np.ndarray | None:
    """States along the straight line p0 -> p1 in (psi, amp, kappa), laid (`lay`) and unwrapped
    state by state from ref, at parameters fine enough that no link turns more than `step`
    between neighbours (the first state is p0's). None where a shape does not fit or it takes
    more than `limit` states."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    t = np.linspace(0.0, 1.0, 33)
    for _ in range(12):
        p = p0 + t[:, None] * (p1 - p0)
        raw = lay(scene.base, scene.link_length, p[:, 0], p[:, 1], p[:, 2])
        if np.isnan(raw).any():
            return None
        states = np.empty_like(raw)
        last = ref
        for i, a in enumerate(raw):
            last = states[i] = _unwrap_to(a, last)
        turn = np.abs(np.diff(states, axis=0)).max(axis=1)
        if (turn <= step).all():
            return states
        split = np.ceil(turn / step * 1.05).astype(int)
        if split.sum() + 1 > limit:
            return None
        t = np.concatenate(
            [np.linspace(t[i], t[i + 1], split[i], endpoint=False) for i in range(len(t) - 1)] + [t[-1:]]
        )
    return None


def _straight(a0: np.ndarray, a1: np.ndarray, step: float) -> np.ndarray:
    """States from a0 to a1 by straight interpolation of the angles, no link turning more than
    `step` between neighbours (a0 first, a1 last)."""
    count = max(1, math.ceil(float(np.abs(a1 - a0).max()) / step))
    t = np.linspace(0.0, 1.0, count + 1)[:, None]
    return a0 + t * (a1 - a0)


class Checker:
    """The exact verifier (kernels/verify.py) on paths of one scene, chunk by chunk, stopping at
    the first touch: obstacles, walls and the envelope, and self-contact."""

    def __init__(self, scene: Scene, substeps: int, device=None, chunk: int = 512):
        import warp as wp

        from manip.kernels import check as check_kernels
        from manip.kernels import verify as verify_kernels
        from manip.scene.arrays import SceneBatch

        self.wp, self.vk = wp, verify_kernels
        self.batch = SceneBatch([scene], device)
        self.chk = check_kernels.check_state(self.batch, substeps)
        self.chunk = chunk
        self.states = 0
        """states checked so far (sub-states not counted)"""

    def start_touches(self, angles: np.ndarray) -> bool:
        """Whether two links of a state touch (the verifier's start check; obstacles are the
        first increment's)."""
        wp = self.wp
        self.chk.self_collided_at.fill_(-1)
        self.vk.check_start(self.chk, wp.array(np.asarray(angles, float)[None], dtype=wp.float64))
        return bool(self.chk.self_collided_at.numpy()[0] >= 0)

    def first_touch(self, path: np.ndarray) -> int:
        """The first increment (1-based) of path (T + 1, nlink) whose motion touches anything,
        -1 where none does (the path's first state is taken as checked)."""
        wp, d = self.wp, self.batch.device
        chk = self.chk
        chk.self_collided_at.fill_(-1)
        collided = wp.full(1, -1, dtype=wp.int32, device=d)
        first = 0
        while first < len(path) - 1:
            count = min(self.chunk, len(path) - 1 - first)
            self.vk.verify(
                chk,
                wp.array(path[first][None], dtype=wp.float64, device=d),
                wp.array(
                    np.ascontiguousarray(path[first + 1 : first + 1 + count][None]),
                    dtype=wp.float64,
                    device=d,
                ),
                wp.full(1, count, dtype=wp.int32, device=d),
                wp.full(1, first, dtype=wp.int32, device=d),
                collided,
                0,
                1,
            )
            self.states += count
            hits = [int(collided.numpy()[0]), int(chk.self_collided_at.numpy()[0])]
            hits = [h for h in hits if h >= 0]
            if hits:
                return min(hits)
            first += count
        return -1


@dataclasses.dataclass
class ShapePlan:
    """What the shape planner found for one scene."""

    path: np.ndarray | None
    """(T + 1, nlink) absolute angles from the start, every state and every motion between
    them clear and free of self-contact; None where no path of the family is"""
    label: str
    """the chosen path's shapes, e.g. 'squeeze 0.999, turn +3.14, arc 0'; '' if none"""
    tried: int
    """paths checked (a shared prefix counts once)"""
    states: int
    """states the verifier checked"""
    seconds: float
    reason: str = ""
    """where no path was clear: where each candidate failed"""
    legs: tuple[int, ...] = ()
    """the chosen path's state index at the end of each leg: opening onto the start's arc,
    compress, rotate, extend (the last is T); () if none"""


def plan_shape(
    scene: Scene, start: np.ndarray, settings: ShapeSettings | None = None, device=None
) -> ShapePlan:
    """Search the family (the module docstring) from `start` for a path to an arc ending at the
    goal, every state checked exactly; the first clear path, or a reason."""
    settings = settings or ShapeSettings()
    t0 = time.perf_counter()
    start = np.asarray(start, float)
    step = settings.step or float(scene.step)
    limit = settings.max_states
    arcs = goal_arcs(scene)

    def done(path, label, tried, reason="", legs=()):
        states = checker.states if checker else 0
        return ShapePlan(path, label, tried, states, time.perf_counter() - t0, reason, legs)

    checker = None
    if not arcs:
        return done(None, "", 0, "the goal is beyond the arm's reach")
    checker = Checker(scene, settings.substeps, device)
    if checker.start_touches(start):
        return done(None, "", 0, "two links touch at the start")
    psi0, _, kappa0 = fit(scene, start)
    laid = lay(scene.base, scene.link_length, [psi0], [0.0], [kappa0])[0]
    if np.isnan(laid).any():
        return done(None, "", 0, "the start's arc does not fit the links")
    opening = _straight(start, _unwrap_to(laid, start), step)
    if len(opening) > limit or checker.first_touch(opening) >= 0:
        return done(None, "", 1, "the start does not open onto its arc")
    half = 0.5 * float(scene.link_length.min())
    tried = 1
    reasons = []
    for squeeze in settings.squeezes:
        amp = squeeze * half
        compress = _leg(scene, (psi0, 0.0, kappa0), (psi0, amp, kappa0), opening[-1], step, limit)
        tried += 1
        if compress is None or checker.first_touch(compress) >= 0:
            reasons.append(f"squeeze {squeeze:g}: compress")
            continue
        prefix = np.concatenate([opening, compress[1:]])
        turns = []
        for psi_g, kappa_g in arcs:
            base_turn = math.remainder(psi_g - psi0, 2.0 * math.pi)
            for turn in (base_turn, base_turn - math.copysign(2.0 * math.pi, base_turn)):
                turns.append((abs(turn), turn, kappa_g))
        for _, turn, kappa_g in sorted(turns):
            tried += 1
            end = (psi0 + turn, amp, kappa_g)
            rotate = _leg(scene, (psi0, amp, kappa0), end, prefix[-1], step, limit - len(prefix))
            if rotate is None or checker.first_touch(rotate) >= 0:
                reasons.append(f"squeeze {squeeze:g}, turn {turn:+.2f}: rotate")
                continue
            extend = _leg(scene, end, (psi0 + turn, 0.0, kappa_g), rotate[-1], step, limit - len(prefix))
            if extend is None or checker.first_touch(extend) >= 0:
                reasons.append(f"squeeze {squeeze:g}, turn {turn:+.2f}: extend")
                continue
            path = np.concatenate([prefix, rotate[1:], extend[1:]])
            if len(path) > limit:
                continue
            label = f"squeeze {squeeze:g}, turn {turn:+.2f}, arc {kappa_g:.3g}"
            ends = np.cumsum([len(opening) - 1, len(compress) - 1, len(rotate) - 1, len(extend) - 1])
            return done(path, label, tried, legs=tuple(int(e) for e in ends))
        break  # compressed, and no turn of it is clear: a looser bundle is longer
    return done(None, "", tried, "; ".join(reasons) or "no candidate")


def _clearances(ctl, states: np.ndarray) -> np.ndarray:
    """The exact smallest link clearance of each of many states (m, nlink) of a one-scene
    controller's arm: the controller's own clearance kernel over the scene repeated, the states
    split across the controller's CPU threads."""
    import warp as wp

    from manip.kernels.control import clearance_kernel
    from manip.kernels.types import Model, Scratch

    d = ctl.batch.device
    states = np.ascontiguousarray(states, dtype=np.float64)

    def piece(part: np.ndarray) -> np.ndarray:
        m = len(part)

        def repeated(cls, struct):
            copy = cls()
            for name, var in cls.vars.items():
                a = getattr(struct, name)
                if isinstance(a, wp.array):
                    a = wp.array(np.repeat(a.numpy(), m, axis=0), dtype=a.dtype, device=d)
                else:  # a struct within (Model.world)
                    a = repeated(var.type, a)
                setattr(copy, name, a)
            return copy

        out = wp.zeros(m, dtype=wp.float64, device=d)
        wp.launch(
            clearance_kernel(),
            dim=m,
            inputs=[
                repeated(Model, ctl.model),
                wp.array(part, dtype=wp.float64, device=d),
                repeated(Scratch, ctl.scratch),
            ],
            outputs=[out],
            device=d,
        )
        return out.numpy().copy()

    if len(states) == 0:
        return np.zeros(0)
    pool = ctl.executor if d.is_cpu else None
    if pool is None or len(states) < 64:
        return piece(states)
    parts = np.array_split(states, pool.nthread)
    return np.concatenate([f.result() for f in [pool.submit(piece, p) for p in parts]])


def _least_clearance(ctl, scene: Scene, states: np.ndarray, every: int = 16) -> float:
    """The smallest exact clearance over many states (m, nlink), exactly, without computing
    each: clearance changes by at most the largest point displacement between two states
    (sum of l_k |d theta_k| along the straight interpolation), so the exact values at every
    `every`-th state bound the rest, and only states whose bound falls below the least value
    found are computed."""
    m = len(states)
    if m == 0:
        return math.inf
    move = np.concatenate([[0.0], np.cumsum(fmath.dot(np.abs(np.diff(states, axis=0)), scene.link_length))])
    known = np.full(m, np.nan)
    picks = np.unique(np.r_[np.arange(0, m, every), m - 1])
    known[picks] = _clearances(ctl, states[picks])
    while True:
        have = np.flatnonzero(~np.isnan(known))
        best = float(np.nanmin(known))
        # each state's bound from the nearest computed state on either side
        left = have[np.clip(np.searchsorted(have, np.arange(m), side="right") - 1, 0, len(have) - 1)]
        right = have[np.clip(np.searchsorted(have, np.arange(m), side="left"), 0, len(have) - 1)]
        bound = np.maximum(known[left] - np.abs(move - move[left]), known[right] - np.abs(move[right] - move))
        todo = np.flatnonzero(np.isnan(known) & (bound < best))
        if not len(todo):
            return best
        known[todo] = _clearances(ctl, states[todo])


def finish(
    scene: Scene, plan: ShapePlan, start: np.ndarray, control, field_settings, device=None, history=True
):
    """The run of a clear path: the path's states, then the controller (settings `control`) in
    the scene's own field from the path's last state to the goal, as one RunResult from
    `start`. With `history`, the history kept, the path's clearances the exact ones of each
    state; without, no history and the least clearance found exactly without computing each
    (`_least_clearance`)."""
    from manip.control.controller import Controller
    from manip.control.runs import without_history
    from manip.field.potential import solve_field
    from manip.scene.arrays import SceneBatch

    batch = SceneBatch([scene], device)
    field = solve_field(batch, field_settings)
    path = plan.path
    ctl = Controller(batch, field, control, initial=[path[-1]])
    if history:  # the start's clearance counts, as in the controller's runs
        clear = _clearances(ctl, path)
        least, clear = float(clear.min()), clear[1:]
    else:
        least = _least_clearance(ctl, scene, path)
    for _ in ctl.run(keep=history):
        pass
    r = ctl.results()[0]
    t = len(path) - 1

    def shifted(at):
        return at + t if at >= 0 else -1

    r = dataclasses.replace(
        r,
        collided_at=shifted(r.collided_at),
        self_collided_at=shifted(r.self_collided_at),
        increments=r.increments + t,
        min_clearance=0.0 if r.collided else float(min(r.min_clearance, least)),
        initial=np.asarray(start, float),
        planned=plan.label,
    )
    if not history:
        return without_history(r)
    zeros = np.zeros(t, np.int32)
    return dataclasses.replace(
        r,
        angles=np.concatenate([path, r.angles[1:]]),
        clearance=np.concatenate([clear, r.clearance]),
        corrections_per_increment=np.concatenate([zeros, r.corrections_per_increment]),
        moved_links=np.concatenate([zeros, r.moved_links]),
        margin=np.concatenate([np.zeros(t), r.margin]),
    )
