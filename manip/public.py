"""The public API: the modules a tool or a user may import, and the names in each (docs/api.md
says what each is). Everything else in manip and manip.kernels is internal. tests/test_layers.py
holds docs/api.md and every script in tools/ to this list."""

PUBLIC: dict[str, tuple[str, ...]] = {
    "manip": (
        "METHOD_NAMES", "__version__", "check_path", "evaluate", "load_scene", "random_scenes", "run",
        "run_variant", "save_record",
    ),
    "manip.scene.files": (
        "Scene", "SceneError", "load_scene", "packaged_names", "packaged_scene_path", "parse_scene",
        "scene_path",
    ),
    "manip.method.methods": (
        "FAST", "METHOD_NAMES", "Method", "PERSIST", "PRESETS", "configuration_clearance", "method",
        "parse_set", "preset", "preset_control", "solve",
    ),
    "manip.field.potential": (
        "Field", "FieldSettings", "descent_path", "field_depth", "launch_pool", "rasterize_field",
        "relax_field", "solve_field",
    ),
    "manip.scene.arrays": ("SceneBatch",),
    "manip.scene.generate": (
        "RANDOM_STARTS", "RandomFields", "horn", "horn_toml", "mirror", "random_scene", "random_scene_toml",
        "random_scenes_made", "drifting", "DRIFT_SPEED",
    ),
    "manip.scene.motion": ("TIME_STEP", "Motion", "obstacle_pose", "wall_pose", "scene_at", "point_speed"),
    "manip.scene.hairpin": ("HAIRPIN_STARTS", "hairpin", "hairpin_lengths", "hairpin_toml"),
    "manip.scene.geometry": (
        "chain_collision", "chain_joints", "chain_self_contact", "chains_clear", "point_segment_distance",
        "segment_distance", "self_contact_pairs",
    ),
    "manip.control.start": ("StartError", "default_start", "start_shape"),
    "manip.planners.shape": ("plan_shape",),
    "manip.planners.plan": (
        "PlanSettings", "dls_goal", "grown", "guided", "laid_configurations", "reach_sets", "two_link_goals",
    ),
    "manip.planners.rail": ("RailResult", "RailSettings", "states_clear"),
    "manip.batch.evaluation": ("evaluate",),
    "manip.batch.distributed": ("ClusterError", "DaskChunks", "available", "connect"),
    "manip.io.record": ("load_record", "record_arrays", "save_npz_atomic"),
    "manip.batch.table": ("TableError", "read_table"),
    "manip.batch.report": ("ReportError", "can_plot", "plot_reach", "reach", "stage_time", "summary"),
    "manip.io.drawing": ("draw_run", "draw_scene", "draw_moving", "save"),
    "manip.io.viewer": ("RunViewer",),
    "manip.cli": ("main",),
}  # fmt: skip
"""module -> the names in it that are public"""
