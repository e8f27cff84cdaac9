"""The public API: the modules a tool or a user may import, and the names in each (docs/api.md
says what each is). Everything else in manip and manip.kernels is internal. tests/test_layers.py
holds docs/api.md and every script in tools/ to this list."""

PUBLIC: dict[str, tuple[str, ...]] = {
    "manip": (
        "METHOD_NAMES", "__version__", "check_path", "evaluate", "load_scene", "random_scenes", "run",
        "run_variant", "save_record",
    ),
    "manip.scene": (
        "Scene", "SceneError", "load_scene", "packaged_names", "packaged_scene_path", "parse_scene",
        "scene_path",
    ),
    "manip.method": (
        "FAST", "METHOD_NAMES", "Method", "PERSIST", "PRESETS", "configuration_clearance", "method",
        "parse_set", "preset", "preset_control", "solve",
    ),
    "manip.field": (
        "Field", "FieldSettings", "descent_path", "field_depth", "launch_pool", "rasterize_field",
        "relax_field", "solve_field",
    ),
    "manip.batch": ("SceneBatch",),
    "manip.generate": (
        "RANDOM_STARTS", "RandomFields", "horn", "horn_toml", "mirror", "random_scene", "random_scene_toml",
        "random_scenes_made", "drifting", "DRIFT_SPEED",
    ),
    "manip.motion": ("TIME_STEP", "Motion", "obstacle_pose", "wall_pose", "scene_at", "point_speed"),
    "manip.hairpin": ("HAIRPIN_STARTS", "hairpin", "hairpin_lengths", "hairpin_toml"),
    "manip.geometry": (
        "chain_collision", "chain_joints", "chain_self_contact", "chains_clear", "point_segment_distance",
        "segment_distance", "self_contact_pairs",
    ),
    "manip.start": ("StartError", "default_start", "start_shape"),
    "manip.shape": ("plan_shape",),
    "manip.plan": (
        "PlanSettings", "dls_goal", "grown", "guided", "laid_configurations", "reach_sets", "two_link_goals",
    ),
    "manip.rail": ("RailResult", "RailSettings", "states_clear"),
    "manip.evaluation": ("evaluate",),
    "manip.distributed": ("ClusterError", "DaskChunks", "available", "connect"),
    "manip.record": ("load_record", "record_arrays", "save_npz_atomic"),
    "manip.table": ("TableError", "read_table"),
    "manip.report": ("ReportError", "can_plot", "plot_reach", "reach", "stage_time", "summary"),
    "manip.drawing": ("draw_run", "draw_scene", "draw_moving", "save"),
    "manip.viewer": ("RunViewer",),
    "manip.cli": ("main",),
}  # fmt: skip
"""module -> the names in it that are public"""
