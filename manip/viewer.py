"""The one module that speaks to Rerun: a run's frames become entities.

Entity paths, per watched scene under `scenes/<name>/`:
- `world/...` (static): envelope, true obstacles as closed strips, walls, goal, and the
  margin ellipses at the scene's minimum and maximum margin;
- `arm/links`, `arm/joints`, `arm/tip` on the `step` sequence timeline (one per increment),
  and `arm/moved`: the links the soft-contact layer moved in that increment, highlighted;
- `world/margin`: the margin ellipses at the margin in use, logged when it changes (eq 13);
- `field` (static): the field's depth ln(2^126 / |phi|) as an image, held cells black;
- `scalars/tip_distance`, `scalars/clearance`, `scalars/corrections`, `scalars/margin` per increment;
- `result` (text): reached / stalled / budget and collided or not.
The controller yields frames and never imports this module; an unwatched run pays nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from manip import geometry
from manip.control import frames_of
from manip.field import field_depth
from manip.kernels import MASK_BITS


def _ellipse(center, radii, angle, n=96) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n + 1)
    x, y = radii[0] * np.cos(t), radii[1] * np.sin(t)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([center[0] + c * x - s * y, center[1] + s * x + c * y], axis=1)


def _flip(points: np.ndarray, height: float) -> np.ndarray:
    """Rerun's 2D view has y down; flip so the envelope shows as in the paper's figures."""
    p = np.array(points, np.float64)
    p[..., 1] = height - p[..., 1]
    return p


def entity(scene_name: str) -> str:
    return f"scenes/{scene_name}"


class RunViewer:
    """A Rerun recording of one or more watched scenes."""

    def __init__(self, application: str, path: Path | str | None = None, spawn: bool = False):
        self.rec = rr.RecordingStream("manip", recording_id=None)
        self.path = Path(path) if path else None
        self.spawn = spawn
        self.scenes = {}
        self.margins = {}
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
        for frame in frames_of(res, key):
            self.log_frame(frame)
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
        if shapes:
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
        if sc.nwall:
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
        if frame.sceneid not in self.scenes:
            return
        root, sc = self.scenes[frame.sceneid]
        hh = float(sc.envelope_size[1])
        self.rec.set_time("step", sequence=frame.increment)
        j = _flip(frame.joint, hh)
        self.rec.log(f"{root}/arm/links", rr.LineStrips2D([j], colors=[200, 30, 30], radii=1.2))
        self.rec.log(f"{root}/arm/joints", rr.Points2D(j, colors=[120, 0, 0], radii=2.0))
        self.rec.log(f"{root}/arm/tip", rr.Points2D(j[-1:], colors=[255, 140, 0], radii=2.0))
        # The links the soft-contact layer moved this increment (ELLIPSE, BACK, projection).
        moved = [j[k : k + 2] for k in range(len(j) - 1) if frame.moved_links & (1 << min(k, MASK_BITS))]
        self.rec.log(f"{root}/arm/moved", rr.LineStrips2D(moved, colors=[30, 120, 255], radii=2.0))
        if frame.margin > 0 and frame.margin != self.margins.get(root) and sc.nobstacle:
            self.margins[root] = frame.margin
            grown = [
                _flip(_ellipse(c, r + frame.margin, a), hh)
                for c, r, a in zip(sc.obstacle_center, sc.obstacle_radii, sc.obstacle_angle, strict=True)
            ]
            self.rec.log(f"{root}/world/margin", rr.LineStrips2D(grown, colors=[120, 120, 255], radii=0.5))
        self.rec.log(f"{root}/scalars/margin", rr.Scalars(float(frame.margin)))
        tip = frame.joint[-1]
        self.rec.log(f"{root}/scalars/tip_distance", rr.Scalars(float(np.linalg.norm(tip - sc.goal))))
        if np.isfinite(frame.clearance):
            self.rec.log(f"{root}/scalars/clearance", rr.Scalars(min(float(frame.clearance), 1e6)))
        self.rec.log(f"{root}/scalars/corrections", rr.Scalars(float(frame.corrections)))

    def log_end(self, result) -> None:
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

    def close(self) -> None:
        self.rec.flush()
        if self.path is not None:
            self.rec.disconnect()
            self.tmp.replace(self.path)
