"""Print the table of docs/road-law.md "What in `typical` costs the reference law" (issue 21):
each shipped road-law design through `typical` and through `typical` with one part changed.

Run from the repository root: ``python docs/road_law_parts.py`` (about 1 minute of CPU).
Each row: ISO 8608 class C at 20 m/s, the sampled loop's exact stationary metrics with the
sensor noise (``stationary_metrics``, full ISO band), and the paper's bump without noise (the
loop of the linear law, as ``dobtune export``'s check), as ratios to the passive car;
the loop crossover and phase margin at the force input.
"""
import os
from dataclasses import replace

from dobtune.analysis.export import linear_part
from dobtune.analysis.frequency import judge, stationary_metrics as ideal_stationary
from dobtune.analysis.implementation import PRESETS, ImplementedLoop
from dobtune.analysis.implementation.spec import Actuator, Sensors
from dobtune.analysis.implementation.stationary import stationary_metrics
from dobtune.model.road import ISO8608
from dobtune.sim.evaluation import evaluate
from dobtune.study.designs import load_design_file

DESIGNS = ("road_law_reference.yaml", "road_law_iso.yaml", "road_law.yaml")
ISO = ISO8608(road_class="C", speed=20.0)
T = PRESETS["typical"]
VARIANTS = {
    "typical": T,
    "no sensor noise": replace(T, sensors=replace(T.sensors, noise=())),
    "full sensors (exact y1..y4), no noise": replace(T, sensors=Sensors(set="full")),
    "no actuator lag": replace(T, actuator=Actuator(saturation=T.actuator.saturation)),
    "no delay": replace(T, delay_samples=0),
    "5 kHz": replace(T, rate_hz=5000.0),
    "kinematic filter 200 Hz": replace(T, sensors=replace(T.sensors, filter_hz=200.0)),
    "leak 0.2 rad/s": replace(T, sensors=replace(T.sensors, leak_rad_s=0.2)),
    "leak 0.05 rad/s": replace(T, sensors=replace(T.sensors, leak_rad_s=0.05)),
}


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    car = load_design_file(os.path.join(root, "configs", "designs", DESIGNS[0])).vehicle
    p_iso = ideal_stationary(judge("passive", None, vehicle=car, road=ISO), ISO)
    p_bump = evaluate("passive", vehicle=car).metrics["acc_rms"]
    print("| design | implementation | ISO Wk / tire / travel | bump acc | crossover (rad/s), phase margin (deg) |")
    print("| --- | --- | --- | --- | --- |")
    for name in DESIGNS:
        df = load_design_file(os.path.join(root, "configs", "designs", name))
        design, gains = df.design(), df.gains_object()
        for label, impl in VARIANTS.items():
            loop = ImplementedLoop(design, gains, impl)
            if not loop.stable():
                print(f"| {name} | {label} | unstable | | |")
                continue
            s = stationary_metrics(loop, ISO)
            iso = " / ".join(f"{s[k] / p_iso[k]:.3f}" for k in ("acc_wk_rms", "tire_load_rms", "susp_travel_rms"))
            bump = ImplementedLoop(design, gains, linear_part(impl)).simulate().metrics()["acc_rms"] / p_bump
            m = loop.margins()
            print(f"| {name} ({df.controller}) | {label} | {iso} | {bump:.3f} | {m['crossover']:.1f}, "
                  f"{m['phase_margin']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
