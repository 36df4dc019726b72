"""The scripted policy under every fault type: the robustness table of docs/estimation.md.

Run ``python benchmarks/fault_table.py`` (about 10 minutes on one core; ``--quick``: one seed,
4 episodes per case). For each case, B episodes of the default cooperative scenario
(topology 1, ``estimate`` mode, random target maneuvers, 30 s) are flown by
:class:`~uav_pursuit_env.control.scripted.ScriptedPolicy` for each seed, and the mean distance to the
formation slot over the last quarter of every episode is averaged over chasers and episodes.
A case passes when that figure is within 2x of its fault-free reference (topology 1, or the
fault-free switching schedule for the switching cases, or the same ring in the target's heading
frame for the heading-frame rows, ``formation_frame="heading"``). ``--json out.json`` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, SensorFaults
from uav_pursuit_env.sim.targets.evasive import EvasiveTarget
from uav_pursuit_env.sim.targets.singer import SingerTarget
from uav_pursuit_env.experiments.episodes import fly_batch
from uav_pursuit_env.scenarios import make_scenario, ring_offsets

RATIO = 2.0
#: The default ring of slots turned by pi: in the target's heading frame chaser 0 (pinned, the one
#: that measures) flies behind the target, which keeps it inside a forward field of view.
BEHIND = tuple((-x, -y, z) for x, y, z in ring_offsets(3, 15.0))


#: (name, setting text, reference case, scenario overrides, chasers excluded from the figure)
CASES = [
    ("fault-free", "topology 1", None, {}, ()),
    ("i.i.d. loss", "20 % per link", "fault-free", dict(faults=FaultConfig(links=LinkFaults(loss=0.2))), ()),
    ("i.i.d. loss", "50 % per link", "fault-free", dict(faults=FaultConfig(links=LinkFaults(loss=0.5))), ()),
    ("bursty loss (Gilbert-Elliott)", "good->bad 2 %, bad->good 10 % per period (17 % bad, 0.5 s bursts)",
     "fault-free", dict(faults=FaultConfig(links=LinkFaults(burst_start=0.02, burst_end=0.1))), ()),
    ("delay", "3 periods (0.15 s)", "fault-free", dict(faults=FaultConfig(links=LinkFaults(delay=3))), ()),
    ("delay", "10 periods (0.5 s)", "fault-free", dict(faults=FaultConfig(links=LinkFaults(delay=10))), ()),
    ("range-limited links", "R_comm = 60 m", "fault-free", dict(faults=FaultConfig(links=LinkFaults(comm_range=60.0))), ()),
    ("range-limited links", "R_comm = 100 m", "fault-free", dict(faults=FaultConfig(links=LinkFaults(comm_range=100.0))), ()),
    ("radio failure", "chaser 1 at t = 5 s (all chasers)", "fault-free",
     dict(faults=FaultConfig(links=LinkFaults(radio_failures=((1, 5.0),)))), ()),
    ("radio failure", "chaser 1 at t = 5 s (chasers 0, 2)", "fault-free",
     dict(faults=FaultConfig(links=LinkFaults(radio_failures=((1, 5.0),)))), (1,)),
    ("switching, fault-free", "one link per member, 1 s dwell, union = ring", None, dict(topology=topo.ring_one_link_at_a_time()), ()),
    ("switching + i.i.d. loss", "as above, 20 % loss", "switching, fault-free",
     dict(topology=topo.ring_one_link_at_a_time(), faults=FaultConfig(links=LinkFaults(loss=0.2))), ()),
    ("seeker dropout", "20 % per period", "fault-free", dict(faults=FaultConfig(sensors=SensorFaults(dropout=0.2))), ()),
    ("seeker field of view", "half-angle 90 deg about the velocity", "fault-free",
     dict(faults=FaultConfig(sensors=SensorFaults(field_of_view=float(np.pi / 2)))), ()),
    ("seeker field of view", "half-angle 120 deg about the velocity", "fault-free",
     dict(faults=FaultConfig(sensors=SensorFaults(field_of_view=float(np.deg2rad(120.0))))), ()),
    ("fault-free, heading-frame slots", "the ring in the target's heading frame, chaser 0 behind it", None,
     dict(formation_frame="heading", offsets=BEHIND), ()),
    ("seeker field of view, heading-frame slots", "half-angle 90 deg about the velocity",
     "fault-free, heading-frame slots",
     dict(formation_frame="heading", offsets=BEHIND, faults=FaultConfig(sensors=SensorFaults(field_of_view=float(np.pi / 2)))),
     ()),
    ("seeker maximum range", "60 m", "fault-free", dict(faults=FaultConfig(sensors=SensorFaults(max_range=60.0))), ()),
    ("glint outliers (gated)", "5 %, 20 sigma x Student-t(2)", "fault-free",
     dict(faults=FaultConfig(sensors=SensorFaults(outlier=0.05))), ()),
    ("seeker bias", "1 m, 0.3 deg, 0.3 deg", "fault-free",
     dict(faults=FaultConfig(sensors=SensorFaults(bias=(1.0, float(np.deg2rad(0.3)), float(np.deg2rad(0.3)))))), ()),
    ("GPS outages", "start 0.5 %, end 5 % per period (9 % of the time, 1 s mean)", "fault-free",
     dict(faults=FaultConfig(sensors=SensorFaults(gps_outage_start=0.005, gps_outage_end=0.05))), ()),
    ("all of: loss, dropout, glint, GPS", "20 %, 20 %, 5 %, as above", "fault-free",
     dict(faults=FaultConfig(links=LinkFaults(loss=0.2), sensors=SensorFaults(
         dropout=0.2, outlier=0.05, gps_outage_start=0.005, gps_outage_end=0.05))), ()),
    ("Singer target", "tau = 5 s, sigma = (1 m/s, 1, 0.3 m/s^2)", "fault-free", dict(target_program=SingerTarget()), ()),
    ("evasive target", "flees chasers within 60 m at 16 m/s, a_h within 3 m/s^2", "fault-free",
     dict(target_program=EvasiveTarget()), ()),
]


def last_quarter_distance(overrides: dict, exclude: tuple[int, ...], seeds: list[int], batch: int) -> tuple[float, int]:
    """Mean last-quarter distance to slot over episodes and (included) chasers; terminations."""
    scenario = make_scenario("cooperative", **overrides)
    keep = [i for i in range(scenario.n_chasers) if i not in exclude]
    figures, ended = [], 0
    for seed in seeds:
        distances, terminated = fly_batch(scenario, batch, seed)
        ended += terminated
        d = distances[:, :, keep]
        figures.append(d[3 * len(d) // 4 :].mean())
    return float(np.mean(figures)), ended


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, 4 episodes per case")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args()
    batch = 4 if args.quick else 8
    seeds = [0] if args.quick else [0, batch, 2 * batch]  # disjoint blocks: episode k of seed s is seed s + k
    results: dict[str, dict] = {}
    print(f"{len(seeds)} seeds x {batch} episodes per case; last-quarter distance to slot (m)\n")
    print("| fault | setting | distance (m) | fault-free (m) | ratio | pass (<= 2x) | terminations |")
    print("|---|---|---|---|---|---|---|")
    for name, setting, reference, overrides, exclude in CASES:
        start = time.perf_counter()
        value, ended = last_quarter_distance(overrides, exclude, seeds, batch)
        key = f"{name}: {setting}"
        results[key] = {"distance": value, "terminations": ended, "seconds": time.perf_counter() - start}
        if reference is None:
            results[name] = results[key]
            print(f"| {name} | {setting} | {value:.2f} | -- | -- | -- | {ended} |")
            continue
        base = results[reference]["distance"]
        ratio = value / base
        results[key].update(reference=base, ratio=ratio, passed=bool(ratio <= RATIO))
        print(f"| {name} | {setting} | {value:.2f} | {base:.2f} | {ratio:.2f} | {'pass' if ratio <= RATIO else 'FAIL'} | {ended} |",
              flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
