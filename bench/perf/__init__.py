"""Benchmarks gathered by ``voxbench perf``.

Each module here defines ``run(quick: bool) -> list[dict]``; a row has ``name``,
``median_ms``, ``target_ms`` (or None), and optionally ``baseline``, ``baseline_ms``,
``ratio`` (baseline / ours, measured in the same run) and ``note``.
"""

MODULES = ("kinematics", "motions", "render", "studio", "hull", "tracker", "fit", "scoring", "throughput", "calibration")
