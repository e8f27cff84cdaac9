"""The one module that speaks to Rerun: a run's frames become entities.

Entity paths, per watched scene under `scenes/<name>/`:
- `world/...` (static): envelope, true obstacles as closed strips, walls, goal, and the
  margin ellipses at the scene's minimum and maximum margin; in a moving scene the obstacles
  and walls on the `step` timeline instead, where they are at each increment;
- `arm/links`, `arm/joints`, `arm/tip` on the `step` sequence timeline (one per increment),
  and `arm/moved`: the links the soft-contact layer moved in that increment, highlighted;
- `world/margin`: the margin ellipses at the margin in use, logged when it changes (eq 13);
- `field` (static): the field's depth ln(2^126 / |phi|) as an image, held cells black;
- `scalars/tip_distance`, `scalars/clearance`, `scalars/corrections`, `scalars/margin` per increment;
- `result` (text): reached / stalled / budget and collided or not.
The controller yields frames and never imports this module; an unwatched run pays nothing.
Frames are buffered and sent a block at a time as columns (`rr.send_columns`): one `rr.log`
call an entity a frame cost about 2 ms a frame (docs/viewer.md).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from manip.field.potential import field_depth
from manip.kernels import MASK_BITS
from manip.scene import geometry, motion


def _ellipse(center, radii, angle, n=96) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n + 1)
    x, y = radii[0] * np.cos(t), radii[1] * np.sin(t)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([center[0] + c * x - s * y, center[1] + s * x + c * y], axis=1)


def _ellipses(sc, grow: float, height: float, n=96) -> np.ndarray:
    """Every obstacle of scene `sc` grown by `grow`, as closed strips flipped for the view
    (nobstacle, n + 1, 2)."""
    t = np.linspace(0, 2 * np.pi, n + 1)
    r = sc.obstacle_radii + grow
    x, y = r[:, :1] * np.cos(t), r[:, 1:] * np.sin(t)
    c, s = np.cos(sc.obstacle_angle)[:, None], np.sin(sc.obstacle_angle)[:, None]
    px = sc.obstacle_center[:, :1] + c * x - s * y
    py = sc.obstacle_center[:, 1:] + s * x + c * y
    return _flip(np.stack([px, py], axis=2), height)


def _flip(points: np.ndarray, height: float) -> np.ndarray:
    """Rerun's 2D view has y down; flip so the envelope shows as in the paper's figures."""
    p = np.array(points, np.float64)
    p[..., 1] = height - p[..., 1]
    return p


def entity(scene_name: str) -> str:
    return f"scenes/{scene_name}"


FLUSH_FRAMES = 5000
"""buffered frames of one scene that are sent at once"""
FLUSH_S = 0.25
"""a scene's buffered frames are sent once they are this old, so a live viewer follows [s]"""


class RunViewer:
    """A Rerun recording of one or more watched scenes."""

    def __init__(self, application: str, path: Path | str | None = None, spawn: bool = False):
        self.rec = rr.RecordingStream("manip", recording_id=None)
        self.path = Path(path) if path else None
        self.spawn = spawn
        self.scenes = {}
        self.margins = {}
        self.pending: dict = {}
        """each scene's frames not yet sent, by key"""
        self.sent_at = time.perf_counter()
        self.tmp = None
        if spawn:
            self.rec.spawn()
        if self.path is not None:
            self.tmp = self.path.with_name(f".{self.path.name}.tmp")
            self.rec.save(self.tmp)
        self.rec.log("description", rr.TextDocument(application), static=True)

    def log_batch(self, controller, watch) -> None:
        """Static entities for every watched scene (called once the controller exists)."""
        names = [sc.name for sc in controller.batch.scenes]
        for sceneid in watch:
            sc = controller.batch.scenes[sceneid]
            name = sc.name if names.count(sc.name) == 1 else f"{sc.name}_{sceneid}"
            self._log_scene(sceneid, name, sc, controller.field, sceneid)
        self._send_blueprint()

    def log_history(self, run, sceneid: int, name: str) -> None:
        """A finished run of a batch, from its kept history: static scene, every increment, end."""
        res = run.results[sceneid]
        key = (id(run), sceneid)
        self._log_scene(key, name, res.scene, run.field, sceneid)
        self._send_blueprint()
        base = getattr(res, "base", None)  # a base on a rail moves: its own per state
        t = len(res.angles)
        self._send(
            key,
            np.arange(t),
            geometry.chain_joints(
                res.scene.base if base is None else base, res.scene.link_length, res.angles
            ),
            np.concatenate([[0], res.moved_links]),
            np.concatenate([[0.0], res.margin]),
            np.concatenate([[np.nan], res.clearance]),
            np.concatenate([[0], res.corrections_per_increment]),
        )
        self.log_end(res)

    def _send_blueprint(self) -> None:
        views = []
        for root, _ in self.scenes.values():
            name = root.rsplit("/", 1)[-1]
            contents = [f"{root}/world/**", f"{root}/arm/**"]
            views.append(rrb.Spatial2DView(origin=root, contents=contents, name=name))
            views.append(rrb.TimeSeriesView(origin=f"{root}/scalars", name=f"{name} scalars"))
        if views:
            self.rec.send_blueprint(rrb.Blueprint(rrb.Grid(*views)))

    def _log_scene(self, key, name: str, sc, field, sceneid: int) -> None:
        root = entity(name)
        self.scenes[key] = (root, sc)
        hh = float(sc.envelope_size[1])
        w = float(sc.envelope_size[0])
        log = self.rec.log
        box = _flip([[0, 0], [w, 0], [w, hh], [0, hh], [0, 0]], hh)
        log(f"{root}/world/envelope", rr.LineStrips2D([box], colors=[0, 0, 0]), static=True)
        shapes = list(zip(sc.obstacle_center, sc.obstacle_radii, sc.obstacle_angle, strict=True))
        if shapes and not sc.moving:  # a moving scene's obstacles and walls: per step (`_send_world`)
            strips = [_flip(_ellipse(c, r, a), hh) for c, r, a in shapes]
            log(
                f"{root}/world/obstacles",
                rr.LineStrips2D(strips, colors=[80, 80, 80], radii=1.0),
                static=True,
            )
            for label, m in (("margin_min", sc.margin[0]), ("margin_max", sc.margin[1])):
                grown = [_flip(_ellipse(c, r + m, a), hh) for c, r, a in shapes]
                log(
                    f"{root}/world/{label}",
                    rr.LineStrips2D(grown, colors=[160, 160, 220], radii=0.3),
                    static=True,
                )
        if sc.nwall and not sc.moving:
            walls = [_flip([a, b], hh) for a, b in zip(sc.wall_start, sc.wall_end, strict=True)]
            log(f"{root}/world/walls", rr.LineStrips2D(walls, colors=[40, 40, 40], radii=1.0), static=True)
        if sc.rail is not None:  # a base on a rail (docs/rail.md): the segment it slides along
            log(
                f"{root}/world/rail",
                rr.LineStrips2D([_flip(sc.rail, hh)], colors=[0, 140, 70], radii=1.5),
                static=True,
            )
        log(
            f"{root}/world/goal",
            rr.Points2D(_flip([sc.goal], hh), colors=[230, 180, 0], radii=6.0),
            static=True,
        )
        phi, fixed = field.phi_scene(sceneid), field.fixed_scene(sceneid)
        depth = field_depth(phi)
        depth = np.where(fixed | (phi == 0), np.nan, depth)
        finite = np.isfinite(depth)
        img = np.zeros(depth.shape, np.uint8)  # held cells black, deep tails dark
        if finite.any():
            lo, hi = np.nanmin(depth), np.nanmax(depth)
            img[finite] = (255 - 200 * (depth[finite] - lo) / max(hi - lo, 1e-12)).astype(np.uint8)
        log(f"{root}/field", rr.Image(np.flipud(img.T)), static=True)

    def log_frame(self, frame) -> None:
        """Buffer one frame; a scene's frames are sent as columns when enough have come or
        enough time has passed (`FLUSH_FRAMES`, `FLUSH_S`), and at `log_end` and `close`."""
        if frame.sceneid not in self.scenes:
            return
        frames = self.pending.setdefault(frame.sceneid, [])
        frames.append(frame)
        if len(frames) >= FLUSH_FRAMES or time.perf_counter() - self.sent_at > FLUSH_S:
            self.flush()

    def flush(self) -> None:
        """Send every buffered frame."""
        for key, frames in self.pending.items():
            if frames:
                self._send(
                    key,
                    np.array([f.increment for f in frames], np.int64),
                    np.array([f.joint for f in frames]),
                    np.array([f.moved_links for f in frames], np.int64),
                    np.array([f.margin for f in frames], np.float64),
                    np.array([f.clearance for f in frames], np.float64),
                    np.array([f.corrections for f in frames], np.float64),
                )
        self.pending = {}
        self.sent_at = time.perf_counter()

    def _send(self, key, steps, joints, moved_links, margin, clearance, corrections) -> None:
        """One scene's increments `steps` as columns on the `step` timeline (a few calls, whatever
        their count): joints (T, nlink + 1, 2), and per increment the moved links' bit mask, the
        margin in use, the clearance (nan: none) and the corrections."""
        root, sc = self.scenes[key]
        hh = float(sc.envelope_size[1])
        rec = self.rec
        steps = np.asarray(steps, np.int64)
        raw, joints = joints, _flip(joints, hh)
        nt, nj = joints.shape[:2]
        ones = np.ones(nt, np.int64)

        def send(path, columns):
            rec.send_columns(path, indexes=[rr.TimeColumn("step", sequence=steps)], columns=columns)

        red = np.tile(np.array([[200, 30, 30, 255]], np.uint8), (nt, 1))
        send(
            f"{root}/arm/links",
            rr.LineStrips2D.columns(strips=joints, colors=red, radii=np.full(nt, 1.2)).partition(ones),
        )
        send(
            f"{root}/arm/joints",
            rr.Points2D.columns(
                positions=joints.reshape(-1, 2),
                colors=np.tile(np.array([[120, 0, 0, 255]], np.uint8), (nt * nj, 1)),
                radii=np.full(nt * nj, 2.0),
            ).partition(np.full(nt, nj, np.int64)),
        )
        orange = np.tile(np.array([[255, 140, 0, 255]], np.uint8), (nt, 1))
        send(
            f"{root}/arm/tip",
            rr.Points2D.columns(positions=joints[:, -1], colors=orange, radii=np.full(nt, 2.0)).partition(
                ones
            ),
        )
        # The links the soft-contact layer moved each increment (ELLIPSE, BACK, projection).
        bit = np.minimum(np.arange(nj - 1), MASK_BITS)
        mask = (np.asarray(moved_links, np.int64)[:, None] >> bit) & 1 == 1
        counts = mask.sum(axis=1).astype(np.int64)
        strips = np.stack([joints[:, :-1], joints[:, 1:]], axis=2)[mask]  # (moved, 2, 2), in order
        total = int(counts.sum())
        send(
            f"{root}/arm/moved",
            rr.LineStrips2D.columns(
                strips=strips,
                colors=np.tile(np.array([[30, 120, 255, 255]], np.uint8), (total, 1)),
                radii=np.full(total, 2.0),
            ).partition(counts),
        )
        # The margin ellipses where eq 13 changes the margin in use: one set of strips a change.
        changes, last = [], self.margins.get(root)
        for t, m in zip(steps, margin, strict=True):
            if m > 0 and m != last and sc.nobstacle:
                changes.append((int(t), float(m)))
                last = m
        if changes:
            self.margins[root] = last
            grown = np.concatenate([_ellipses(sc, m, hh) for _, m in changes])
            nobs = np.full(len(changes), sc.nobstacle, np.int64)
            rec.send_columns(
                f"{root}/world/margin",
                indexes=[rr.TimeColumn("step", sequence=[t for t, _ in changes])],
                columns=rr.LineStrips2D.columns(
                    strips=grown,
                    colors=np.tile(np.array([[120, 120, 255, 255]], np.uint8), (len(grown), 1)),
                    radii=np.full(len(grown), 0.5),
                ).partition(nobs),
            )
        if sc.moving:
            self._send_world(root, sc, steps, hh)
        send(f"{root}/scalars/margin", rr.Scalars.columns(scalars=np.asarray(margin, np.float64)))
        distance = np.linalg.norm(raw[:, -1] - sc.goal, axis=1)
        send(f"{root}/scalars/tip_distance", rr.Scalars.columns(scalars=distance))
        clear = np.asarray(clearance, np.float64)
        finite = np.isfinite(clear)
        if finite.any():
            rec.send_columns(
                f"{root}/scalars/clearance",
                indexes=[rr.TimeColumn("step", sequence=steps[finite])],
                columns=rr.Scalars.columns(scalars=np.minimum(clear[finite], 1e6)),
            )
        send(f"{root}/scalars/corrections", rr.Scalars.columns(scalars=np.asarray(corrections, np.float64)))

    def _send_world(self, root: str, sc, steps: np.ndarray, hh: float) -> None:
        """A moving scene's obstacles and walls where they are at each of the steps (step k at
        k [time] step seconds), on the `step` timeline."""
        times = [float(k) * sc.time_step for k in steps]
        if sc.nobstacle:
            strips = []
            for t in times:
                center, angle = motion.obstacle_pose(sc, t)
                shapes = zip(center, sc.obstacle_radii, angle, strict=True)
                strips += [_flip(_ellipse(c, r, a, 48), hh) for c, r, a in shapes]
            self._send_strips(f"{root}/world/obstacles", steps, strips, sc.nobstacle, 80)
        if sc.nwall:
            walls = []
            for t in times:
                start, end = motion.wall_pose(sc, t)
                walls += [_flip([a, b], hh) for a, b in zip(start, end, strict=True)]
            self._send_strips(f"{root}/world/walls", steps, walls, sc.nwall, 40)

    def _send_strips(self, path: str, steps: np.ndarray, strips: list, per_step: int, grey: int) -> None:
        """Line strips, `per_step` of them at each of the steps, grey, on the `step` timeline."""
        colors = np.tile(np.array([[grey, grey, grey, 255]], np.uint8), (len(strips), 1))
        self.rec.send_columns(
            path,
            indexes=[rr.TimeColumn("step", sequence=steps)],
            columns=rr.LineStrips2D.columns(
                strips=np.array(strips), colors=colors, radii=np.full(len(strips), 1.0)
            ).partition(np.full(len(steps), per_step, np.int64)),
        )

    def log_end(self, result) -> None:
        self.flush()
        for root, sc in self.scenes.values():
            if result.scene is not sc:
                continue
            hh = float(sc.envelope_size[1])
            touched = f"COLLIDED at increment {result.collided_at}" if result.collided else "no collision"
            text = (
                f"{result.status}; {touched}; "
                f"{result.increments} increments; tip {result.tip_error:.2f} from goal; "
                f"min clearance {result.min_clearance:.3f}"
            )
            self.rec.log(f"{root}/result", rr.TextDocument(text), static=True)
            if result.angles is not None:
                base = getattr(result, "base", None)  # a base on a rail moves: its own per state
                base = sc.base if base is None else base
                tips = geometry.chain_joints(base, sc.link_length, result.angles)[:, -1]
                self.rec.log(
                    f"{root}/world/tip_path",
                    rr.LineStrips2D([_flip(tips, hh)], colors=[255, 140, 0]),
                    static=True,
                )

    def discard(self) -> None:
        """Stop recording and leave no file."""
        self.pending = {}
        self.rec.disconnect()
        if self.tmp is not None:
            self.tmp.unlink(missing_ok=True)

    def close(self) -> None:
        self.flush()
        self.rec.flush()
        if self.path is not None:
            self.rec.disconnect()
            self.tmp.replace(self.path)
