"""voxbench simulate: generate a scenario's ground-truth motion and write it."""

from __future__ import annotations

from bench.commands.scenario_args import add_scenario_arguments, scenario_from_args


def add_arguments(p) -> None:
    add_scenario_arguments(p)


def run(args) -> int:
    # bench's modules load when the command runs (mujoco, scipy, pandas, the tracker: seconds), not for --help
    from bench.run_folder import prepare
    from bench.world.sequence import generate_sequence, write_truth

    scenario = scenario_from_args(args)
    prepare(args.out, clear=False)
    seq = generate_sequence(scenario)
    prepare(args.out)
    paths = write_truth(seq, args.out)
    c = seq.checks
    slip = c.get("stance_slip", {}).get("max_step_slip_m")
    extra = f", max stance slip {slip * 100:.1f} cm" if slip is not None else ""
    if c.get("flight_g_fit") and seq.kind in ("jump", "run"):
        extra += f", flight g fit {min(c['flight_g_fit']):.2f}..{max(c['flight_g_fit']):.2f} m/s²"
    res = c.get("motion", {}).get("retarget_mean_residual_mm")
    if res is not None:
        extra += f", retargeting mean residual {res:.1f} mm"
    vol = c["capture_volume"]
    if not vol["inside"]:
        o = vol["first_outside"]
        extra += (f"; the scene leaves the capture volume (frame {o['frame']}: {o['geom']} at "
                  f"{o['axis']} = {o['coordinate_m']:.2f} m), so voxbench run would refuse it")
    print(f"{scenario.name}: {c['frames']} frames of {seq.kind} at {c['fps']:g} fps; checks passed "
          f"(floor {c['floor_max_penetration_m'] * 1000:.1f} mm, self {c['self_max_penetration_m'] * 1000:.1f} mm"
          f"{extra}) -> {paths['truth.parquet'].parent}")
    return 0
