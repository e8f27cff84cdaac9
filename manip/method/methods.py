"""Methods: how `manip run`, `manip batch` and `manip.run` move an arm (README, Command line).

- `default`: the project's method. It escalates over the batch, each stage taking only the
  scenes that no earlier stage reached:
  1. `fast`: the slide controller at full speed (descent proposal, soft contacts, renorm,
     stride, freeze) in the scene's own field;
  2. `shape`: the shape planner (manip/planners/shape.py): the whole arm moved through zigzags laid
     on arcs (compress, rotate, extend), every state checked exactly with self-contact as a
     collision, the persistent controller finishing the approach. It takes the scenes not
     reached and also the scenes reached only with two links touching, and replaces a result
     only by a run that reaches with no collision and no self-contact; a scene whose start
     already has links touching is refused at once (no run from it can be free of them). It
     cannot be the first stage;
  3. `persist`: the slide controller that keeps trying (random pushes out of local minima,
     longer stall window) in the same field;
  4. `sweep`: moving scenes only: the persistent controller in fields in which each moving
     ellipse has SWEEP_COPIES copies where it will be up to a horizon later (`SWEEPS`: 8 to
     256 s), moving with it, re-solved as the world moves, all in one batch, so the route keeps
     off where the obstacles are going; the controller, the net and the verifier see the world
     as it is; the reached run with the fewest increments is kept;
  5. `variants`: the persistent controller in cheap field variants, all in one batch: fields
     whose obstacles are grown by multiples of the largest margin (so the route avoids gaps
     the arm cannot pass), on twice the grid, converged or not; the reached run with the
     fewest increments is kept;
  6. `plan`: the planner (`plan_scenes` here, over manip/planners/plan.py): goal configurations laid
     link by link from the base (kernels/lay.py), route fields round them, the persistent
     controller in each, every scene's route fields of a round in one batch. Where no goal
     configuration is found and the reachable sets prove that none exists, the scene ends
     `infeasible`.
  7. `rail`: a scene whose base slides on a rail (`arm.rail`, docs/rail.md) is this stage's
     alone (manip/planners/rail.py): follow-the-leader insertion along a family of tip paths, each
     checked exactly with a moving base, the persistent controller finishing from where the
     base stops. The other stages take only fixed bases.
  Every stage runs with the exact verifier and the safety net; a scene's result is one whole
  run from its start, the run of the stage that reached (`stage`), or where none did the last
  run a stage made (the planner and the shape planner keep the earlier run where they find
  nothing), its `stage` then the last stage that ran on the scene. A scene that gives no start
  gets the default start in each variant's own field; where none can be laid in its own field,
  its result has status `no start` and no run (`manip.control.runs.no_start_result`).
- `paper`: the method as docs/method.md reads it (settling, margin ellipses, ELLIPSE, BACK, eq 13), plus
  the exact safety net.
- `settle`: Graham's settling alone (paper Fig. 9d): no geometric layer.

Every stage (manip/method/stages.py) answers the same two calls: `takes(result)`, whether it takes a
scene whose run so far is `result`, and `run(open)`, the new run of each scene it takes (or
None: the scene keeps its run); `ControlStage` (fast, persist, variants; `MovingStage`, sweep), `ShapeStage`,
`PlanStage` and `RailStage` implement them; `_solve_fixed` is one loop over the fixed-base
stages, and `solve` gives the rail scenes to the rail stage through the same call.
`method(name, overrides)` builds a `Method`; `overrides` sets any `ControlSettings` field in
every stage (`--set KEY=VALUE`), and `stages` picks which of the default's stages run.
`solve(scenes, how)` is how every run happens (the command line, the API, tools and tests):
`how` a Method, a method's name, or one controller's `ControlSettings` (a method of that one
stage); it returns a `MethodRun`. The named presets are `--set` lines (`PRESETS`; `preset`,
`preset_control`).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
import typing
from collections.abc import Sequence

import numpy as np

from manip import METHOD_NAMES, progress
from manip.control.controller import Controller, ControlSettings
from manip.control.runs import BatchRun, frames_of, without_history
from manip.field.potential import FieldSettings, solve_field
from manip.method.stages import (
    ControlStage,
    MovingStage,
    Open,
    PlanStage,
    RailStage,
    ShapeStage,
    Stage,
    Variant,
)
from manip.planners.plan import PlanSettings
from manip.planners.rail import RailSettings
from manip.planners.rail import frames as rail_frames
from manip.planners.rail import without_history as rail_without_history
from manip.planners.shape import ShapeSettings
from manip.scene.arrays import SceneBatch
from manip.scene.files import Scene, SceneError


@dataclasses.dataclass(frozen=True)
class Method:
    name: str
    stages: tuple[Stage, ...]
    overrides: dict = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict:
        """Every setting of every stage, as JSON types (a new dict each call)."""
        return json.loads(self._json_text)

    @functools.cached_property
    def _json_text(self) -> str:
        """`to_json`'s text, made once a Method (a frozen dataclass: it never changes)."""
        return json.dumps(self._json())

    def _json(self) -> dict:
        return {
            "method": self.name,
            "overrides": {k: _jsonable(v) for k, v in self.overrides.items()},
            "stages": [
                {
                    "name": st.name,
                    "variants": [
                        {
                            "control": v.control.to_json(),
                            "grow": v.grow,
                            "grid": v.grid,
                            "converge": v.converge,
                        }
                        for v in st.variants
                    ],
                    "plan": dataclasses.asdict(st.plan) if st.plan is not None else None,
                    "shape": dataclasses.asdict(st.shape) if st.shape is not None else None,
                    "rail": dataclasses.asdict(st.rail) if st.rail is not None else None,
                }
                for st in self.stages
            ],
        }


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


PAPER = ControlSettings(mode="paper")
"""the paper's method as read (the `paper` method's one stage)"""
SETTLE = ControlSettings(mode="settle", net=False)
"""Graham's settling alone (the `settle` method's one stage)"""
SLIDE = ControlSettings(mode="slide", margin_shape="offset", approach=5.0, proposal="descent", tip_weight=6.0)
"""the slide controller at one d_theta a step, the base of the default's stages and the presets"""
SELF_CONTACT = {"self_collision": True, "start": "route"}
"""what the default method's controllers add to the presets they start from: links keep off
each other (`ControlSettings.self_collision`), from a start that does not cross itself"""
FAST = dataclasses.replace(SLIDE, renorm=True, stride=4.0, freeze=200, net_room=1.0, **SELF_CONTACT)
"""the fast pass's controller: slide at full speed (renorm, stride, freeze, full-room net)"""
PERSIST = dataclasses.replace(
    SLIDE, shake=(300, 300), shake_grow=1.3, shake_near=True, floor="start", stall=6000, renorm=True,
    stride=4.0, **SELF_CONTACT,
)  # fmt: skip
"""the persistent pass's controller: random pushes out of local minima, a longer stall window"""
VARIANT_FIELDS = ((2.0, 2, True), (1.0, 2, False), (0.0, 2, True))
"""(grow, grid, converge) of the variants stage: chosen on random seeds 0-999 as the smallest set
that reaches every scene the full grid of grow {0, 1, 2} x grid {1, 2} x converged {no, yes}
reaches after the persistent pass (a greedy cover), and checked on held-out seeds 10000-10999
(docs/results.md)"""
SWEEPS = (8.0, 16.0, 32.0, 64.0, 128.0, 256.0)
"""the sweep stage's horizons [s] (`Variant.sweep`): each a field of a moving scene with its
moving ellipses copied SWEEP_COPIES (16) times where they will be up to that long after, the
copies moving with the world. Chosen on drifting random fields 0-399 (`manip batch --random
400 --moving`, docs/results.md): copies that stay where they will be at 0-256 s (a static
field) reach fewer (372 against 377), as do 8 copies (376) and horizons 4-512 s (376)"""
STAGE_NAMES = ("fast", "persist", "variants", "plan", "shape", "rail", "sweep")
"""the stages `--set stages=...` may name (in any order; the CSV's `<stage>_s` columns in this one)"""
DEFAULT_STAGES = ("fast", "shape", "persist", "sweep", "variants", "plan", "rail")
"""the stages the default method runs. The shape stage gives up cheaply where its family does
not apply (docs/method.md, tools/shape_fields.py: a median of 6.6 ms a random field from its
`across` start, 0.9 ms from the accordion, whose fold has links touching), so it runs right
after the fast stage: on the scenes it reaches the persistent stage is not needed. The planner
is last: it costs about 1.7 s a scene it takes (docs/results.md). The rail stage takes the scenes
with a base on a rail (`arm.rail`) and only those; no other stage takes them"""


def _default_stages(overrides: dict) -> dict[str, Stage]:
    fast = dataclasses.replace(FAST, **overrides)
    persist = dataclasses.replace(PERSIST, **overrides)
    return {
        "fast": ControlStage("fast", (Variant(fast),)),
        "persist": ControlStage("persist", (Variant(persist),)),
        "variants": ControlStage("variants", tuple(Variant(persist, g, m, c) for g, m, c in VARIANT_FIELDS)),
        "sweep": MovingStage("sweep", tuple(Variant(persist, sweep=t) for t in SWEEPS)),
        "plan": PlanStage("plan", (Variant(persist),), PlanSettings()),
        "shape": ShapeStage("shape", (Variant(persist),), shape=ShapeSettings()),
        "rail": RailStage("rail", (Variant(persist),), rail=RailSettings()),
    }


def control_fields() -> dict[str, type]:
    """ControlSettings fields that `--set` may change, with their types."""
    hints = typing.get_type_hints(ControlSettings)
    return {f.name: hints[f.name] for f in dataclasses.fields(ControlSettings) if f.name != "mode"}


SCENE_KEYS = {
    "grid": "--grid",
    "iterations": "--iterations",
    "step": "--step",
    "control_points": "--control-points",
    "margin": "control.margin",
    "tolerance": "goal.tolerance",
}
"""scene keys that `--set` does not take: the flag that overrides each, or its key in the file"""


def parse_set(items: Sequence[str]) -> dict:
    """`--set KEY=VALUE` items to a dict of typed values; ValueError names the bad item."""
    fields = control_fields()
    out: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        if key == "stages":
            names = tuple(x.strip() for x in text.split(",") if x.strip())
            bad = [x for x in names if x not in STAGE_NAMES]
            if not names or bad:
                raise ValueError(f"--set stages={text}: stages are a comma list of {', '.join(STAGE_NAMES)}")
            out[key] = names
            continue
        if key in SCENE_KEYS:
            flag = SCENE_KEYS[key]
            how = f"use {flag} {text}" if flag.startswith("--") else f"give it in the scene file ({flag})"
            raise ValueError(f"--set {key}: a scene setting, not a controller one; {how}")
        if key not in fields:
            raise ValueError(f"--set {key}: unknown setting (known: stages, {', '.join(sorted(fields))})")
        out[key] = _parse_value(key, text, fields[key])
    return out


def _parse_value(key: str, text: str, kind):
    def bad():
        return ValueError(f"--set {key}={text}: not a valid {getattr(kind, '__name__', kind)}")

    origin = typing.get_origin(kind)
    if kind is bool:
        low = text.lower()
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise bad()
    if kind is int:
        try:
            return int(text)
        except ValueError:
            raise bad() from None
    if kind is float:
        try:
            return float(text)
        except ValueError:
            raise bad() from None
    if origin is tuple:
        try:
            return tuple(int(x) for x in text.split(","))
        except ValueError:
            raise bad() from None
    if kind is str:
        return text
    if type(None) in typing.get_args(kind):  # int | None
        if text.lower() == "none":
            return None
        inner = next(a for a in typing.get_args(kind) if a is not type(None))
        return _parse_value(key, text, inner)
    raise bad()


def method(name: str = "default", overrides: dict | None = None) -> Method:
    """The method `name` with `overrides` applied (ValueError for an unknown name or a bad
    value, naming the key). Without overrides, the one Method of that name (built once)."""
    if not overrides and name in METHOD_NAMES:
        return _plain_method(name)
    return _build_method(name, overrides)


@functools.cache
def _plain_method(name: str) -> Method:
    return _build_method(name, None)


def _build_method(name: str, overrides: dict | None) -> Method:
    overrides = dict(overrides or {})
    stages = overrides.pop("stages", None)
    if name not in METHOD_NAMES:
        raise ValueError(f"method must be one of {', '.join(METHOD_NAMES)}, got {name!r}")
    if name in ("paper", "settle"):
        if stages is not None:
            raise ValueError(f"--set stages: only the default method has stages, not {name!r}")
        control = dataclasses.replace({"paper": PAPER, "settle": SETTLE}[name], **overrides)
        return Method(name, (ControlStage(name, (Variant(control),)),), overrides)
    fixed = [s for s in stages or () if s != "rail"]
    if fixed and fixed[0] == "shape":
        raise ValueError("--set stages: shape takes the scenes an earlier stage leaves; it cannot be first")
    table = _default_stages(overrides)
    picked = tuple(table[s] for s in (stages or DEFAULT_STAGES))
    if stages is not None:
        overrides["stages"] = stages
    return Method(name, picked, overrides)


@dataclasses.dataclass
class MethodRun(BatchRun):
    """`BatchRun` of a method: `results[i].stage` says which stage reached scene i."""

    method: Method | None = None
    stage_s: dict = dataclasses.field(default_factory=dict)
    """wall time of each stage over the whole batch [s]"""

    def settings_json(self) -> str:
        return json.dumps(
            {"field": dataclasses.asdict(self.field_settings), **self.method.to_json()}, sort_keys=True
        )


def _as_method(how: Method | str | ControlSettings) -> Method:
    """A Method from a method's name, a Method, or one controller (a method of that one stage,
    named `control`)."""
    if isinstance(how, str):
        return method(how)
    if isinstance(how, ControlSettings):
        return Method("control", (ControlStage("control", (Variant(how),)),))
    return how


def solve(
    scenes: Sequence[Scene],
    how: Method | str | ControlSettings = "default",
    field_settings: FieldSettings | None = None,
    device: str | None = None,
    keep: bool | Sequence[int] = False,
    watch: Sequence[int] = (),
    on_frame=None,
    on_start=None,
) -> MethodRun:
    """Run `how` on every scene and return the results (`_solve_fixed` for the scenes with a
    fixed base). A scene with a base on a rail is the rail stage's alone (`run_rail`); a method
    without that stage refuses it (SceneError naming the scene and arm.rail). With rail scenes in
    the batch the field is solved for every scene (the run's `field`, as the CSV's measures
    need), and again for the fixed scenes in their own batch."""
    how = _as_method(how)
    rails = [i for i, sc in enumerate(scenes) if sc.rail is not None]
    if not rails:
        return _solve_fixed(scenes, how, field_settings, device, keep, watch, on_frame, on_start)
    stage = next((st for st in how.stages if isinstance(st, RailStage)), None)
    if stage is None:
        raise SceneError(
            scenes[rails[0]].source,
            "arm.rail",
            f"a base on a rail moves only in the default method's rail stage (method {how.name!r} has none)",
        )
    field_settings = field_settings or FieldSettings()
    n = len(scenes)
    keep_ids = set(range(n)) if keep is True else set(keep or ())
    fixed = [i for i in range(n) if scenes[i].rail is None]
    t0 = time.perf_counter()
    batch = SceneBatch(list(scenes), device)
    field = solve_field(batch, field_settings)
    t1 = time.perf_counter()
    if on_start is not None:
        on_start(_Started(batch, field), watch)
    results: list = [None] * n
    stage_s: dict = {}
    control = stage.variants[0].control
    if fixed:
        rest = dataclasses.replace(
            how, stages=tuple(st for st in how.stages if not isinstance(st, RailStage))
        )
        if not rest.stages:
            raise SceneError(
                scenes[fixed[0]].source, "--set stages", "a fixed base needs a stage other than rail"
            )
        where = {i: k for k, i in enumerate(fixed)}

        def frame_to_batch(frame):
            on_frame(dataclasses.replace(frame, sceneid=fixed[frame.sceneid]))

        sub = _solve_fixed(
            [scenes[i] for i in fixed], rest, field_settings, device,
            [where[i] for i in fixed if i in keep_ids], [where[i] for i in watch if i in where],
            frame_to_batch if on_frame is not None else None, None,
        )  # fmt: skip
        for k, i in enumerate(fixed):
            results[i] = sub.results[k]
        stage_s.update(sub.stage_s)
        control = sub.control
    ts = time.perf_counter()
    progress.set_stage(stage.name)
    open_ = Open(
        [scenes[i] for i in rails], [None] * len(rails), [None] * len(rails),
        [i in keep_ids or i in watch for i in rails], field_settings, batch.device.alias,
    )  # fmt: skip
    runs, seconds = stage.run(open_)
    for i, r, sec in zip(rails, runs, seconds, strict=True):
        results[i] = dataclasses.replace(
            r,
            stage_s={"rail": sec},
            field_iterations=int(field.iterations[i]),
            field_s=(t1 - t0) / n,
            run_s=sec,
        )
    stage_s["rail"] = time.perf_counter() - ts
    out = MethodRun([], field, t1 - t0, time.perf_counter() - t1, field_settings, control, how, stage_s)
    settings = out.settings_json()
    results = [dataclasses.replace(r, settings_json=settings) for r in results]
    for sceneid in watch:
        if on_frame is not None and scenes[sceneid].rail is not None:
            for frame in rail_frames(results[sceneid], sceneid):
                on_frame(frame)
    # the fixed scenes' results are as _solve_fixed left them; the rail scenes' kept only if asked
    out.results = [
        r if i in keep_ids or scenes[i].rail is None else rail_without_history(r)
        for i, r in enumerate(results)
    ]
    return out


@dataclasses.dataclass
class _Started:
    """What `solve`'s `on_start` is given where the batch holds rail scenes: the whole batch and
    its field (the viewer's `log_batch` reads these two)."""

    batch: SceneBatch
    field: object


def _solve_fixed(
    scenes: Sequence[Scene],
    how: Method | str = "default",
    field_settings: FieldSettings | None = None,
    device: str | None = None,
    keep: bool | Sequence[int] = False,
    watch: Sequence[int] = (),
    on_frame=None,
    on_start=None,
) -> MethodRun:
    """Run `how` on every scene (one batch a stage) and return the results. Watched scenes'
    frames come as the first stage runs for a one-stage method, else after the last stage,
    replayed from the run each scene ended with."""
    how = _as_method(how)
    field_settings = field_settings or FieldSettings()
    n = len(scenes)
    keep_ids = set(range(n)) if keep is True else set(keep or ())
    track = keep_ids | set(watch)
    stages = [st for st in how.stages if not isinstance(st, RailStage)]  # it takes no fixed base
    if not stages:
        raise SceneError(
            scenes[0].source if scenes else "", "--set stages", "a fixed base needs a stage other than rail"
        )
    first = stages[0]
    one_stage = len(stages) == 1 and isinstance(first, ControlStage) and len(first.variants) == 1
    batch = SceneBatch(list(scenes), device)
    t0 = time.perf_counter()
    field = solve_field(batch, field_settings)
    t1 = time.perf_counter()
    ctl = Controller(batch, field, first.variants[0].control)
    if on_start is not None:
        on_start(ctl, watch)
    progress.set_stage(first.name)
    if one_stage:
        for frame in ctl.run(watch=watch, keep=keep):
            if on_frame is not None:
                on_frame(frame)
    else:
        for _ in ctl.run(keep=track):
            pass
    t2 = time.perf_counter()
    results = [dataclasses.replace(r, stage=first.name) for r in ctl.results()]
    starts = ctl.initial
    stage_s = {first.name: (t1 - t0) + (t2 - t1)}
    share = {i: {first.name: stage_s[first.name] / max(n, 1)} for i in range(n)}
    # A first stage with a planner or field variants is run whole after its controller's run
    # in the scene's own field, on the scenes that run leaves.
    whole = not isinstance(first, ControlStage) or len(first.variants) > 1
    for stage in stages if whole else stages[1:]:
        todo = [i for i, r in enumerate(results) if stage.takes(r)]
        if not todo:
            continue
        ts = time.perf_counter()
        progress.set_stage(stage.name)
        open_ = Open(
            [scenes[i] for i in todo], [starts[i] for i in todo], [results[i] for i in todo],
            [i in track for i in todo], field_settings, batch.device.alias,
        )  # fmt: skip
        runs, seconds = stage.run(open_)
        for i, r, sec in zip(todo, runs, seconds, strict=True):
            if r is not None:
                results[i] = r
            share[i][stage.name] = share[i].get(stage.name, 0.0) + sec
            if not results[i].reached:  # a scene no stage has reached names the last stage that ran on it
                results[i] = dataclasses.replace(results[i], stage=stage.name)
        stage_s[stage.name] = stage_s.get(stage.name, 0.0) + time.perf_counter() - ts
    t3 = time.perf_counter()
    out = MethodRun([], field, t1 - t0, t3 - t1, field_settings, first.variants[0].control, how, stage_s)
    settings = out.settings_json()
    results = [
        dataclasses.replace(
            r,
            stage_s=share[i],
            settings_json=settings,
            field_iterations=int(field.iterations[i]),
            field_s=(t1 - t0) / max(n, 1),
            run_s=sum(share[i].values()) - (t1 - t0) / max(n, 1),
        )  # fmt: skip
        for i, r in enumerate(results)
    ]
    if not one_stage:
        for sceneid in watch:
            if on_frame is not None:
                for frame in frames_of(results[sceneid], sceneid):
                    on_frame(frame)
        results = [r if i in keep_ids else without_history(r) for i, r in enumerate(results)]
    out.results = results
    return out


def configuration_clearance(scene: Scene, angles: np.ndarray) -> float:
    """A configuration's smallest link clearance as the controller computes it at a start
    (kernels/control.py: exact within its reach of a few margins, a lower bound beyond) [units]."""
    batch = SceneBatch([dataclasses.replace(scene, initial=np.asarray(angles, float))])
    return float(Controller(batch, solve_field(batch, FieldSettings()), SLIDE).start_clearance()[0])


_LINES = ("self_collision=false", "start=along")
_SLIDE_SET = ("stages=fast", *_LINES, "renorm=false", "stride=1", "freeze=0", "net_room=0.5")
PRESETS = {
    "paper": ("--method paper",),
    "settle": ("--method settle",),
    "slide-fast": ("stages=fast", *_LINES),
    "slide": _SLIDE_SET,
    "slide-eq6": (*_SLIDE_SET, "proposal=settle", "tip_weight=1"),
    "slide-follow": (*_SLIDE_SET, "proposal=follow", "follow_weight=10"),
    "slide-shake": (*_SLIDE_SET, "shake=300,150"),
    "slide-explore": (*_SLIDE_SET, "proposal=follow", "follow_weight=10", "shake=200,400"),
    "slide-persist-stride": ("stages=persist", *_LINES),
    "slide-persist": ("stages=persist", *_LINES, "renorm=false", "stride=1"),
    "slide-route": ("stages=persist,plan", *_LINES),
}
"""The named controller presets as command lines: `--method NAME` or the default method's
`--set KEY=VALUE` items (docs/presets.md; tests/test_method.py holds that table to this one).

What each is (docs/method.md, "Methods"; docs/results.md):
- settle: Graham's settling alone, eq 6 (paper Fig. 9d);
- paper: the method as read: settling, ELLIPSE, BACK, dynamic margins, plus the exact net;
- slide-eq6: eq 6's proposal, projected onto the soft contacts (moving pivot), true-gap
  margins, final approach;
- slide: the same with the descent proposal (route distance, tip weighted): the default
  improvement;
- slide-shake: slide, and after 300 increments without progress 150 increments pushed along a
  random joint-space direction (alternating with descent) to leave a local minimum;
- slide-persist: slide-shake that keeps trying: the net's floor capped by half the start's
  clearance (a start nearer than m_min / 2 to something can move), the shake also within the
  final approach, shake windows 300 long growing 1.3 times per window, and a stall window of
  6000 (chosen on random seeds 0-999, checked on seeds 10000-10999);
- slide-follow: slide plus follow-the-leader, every joint pulled toward the tip's past path;
- slide-explore: slide-follow with the shake after 200 increments, 400 long (chosen on random
  seeds 0-999, checked on seeds 10000-10999);
- slide-route: slide-persist-stride, and where it does not reach, a planned route (manip/planners/plan.py:
  goal configurations from the reachable sets, a field restricted to a tube round each, the
  same controller from the same start in each); slow (a minute or more a planned scene);
- slide-fast: slide that keeps full speed: the projected step scaled back to d_theta and
  projected again (renorm), and up to 4 d_theta where the arm is 4 times its step's motion
  from anything (stride; the verifier checks such steps as densely as the others). Set from
  first principles, not tuned: measured on seeds 0-999 and 10000-10999 (docs/results.md). An arm that
  has come to rest (200 increments without progress, no angle more than d_theta from where it
  was) stops as frozen rather than wait out the stall window (freeze; chosen on seeds 0-999,
  the same reach there and on 10000-10999, a fifth fewer increments); the safety net lets a
  link use all its room to the floor in one advancement step, not half (net_room 1: the
  guarantee, no clearance below the floor all along the motion, is the same);
- slide-persist-stride: slide-persist with slide-fast's renorm and stride: it reaches more
  (97.7 % of seeds 0-999 against 97.0; held out 97.1 against 96.5), in a third fewer
  increments, about 1.07x the runs/s."""


def preset(name: str) -> Method:
    """The Method that runs preset `name` (PRESETS) as its first stage."""
    lines = PRESETS[name]
    if lines[0].startswith("--method "):
        return method(lines[0].split()[1])
    return method("default", parse_set(lines))


def preset_control(name: str) -> ControlSettings:
    """The controller of preset `name`'s first stage (what a tool varies with
    dataclasses.replace and runs with `solve`)."""
    return preset(name).stages[0].variants[0].control
