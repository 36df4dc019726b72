"""Target estimation on the default task: who holds an estimate, how consistent it is, and what the
scripted policy makes of it.

Run ``python benchmarks/target_estimation.py`` (about a minute). For the ``cooperative`` task in
``estimate`` mode (topology 1: only chaser 0 is pinned and measures; the others hold what fusion
over the links gives them, docs/dissertation.md#fusion), fault-free and with 20 % i.i.d. packet
loss, over ``--episodes`` episodes seeded like the evaluation table (``baselines.evaluate``):

* ``held``: the share of steps after the first 5 s at which each chaser holds a target estimate;
* ``coverage``: the share of those steps at which the NEES of its ``[p, v]`` estimate (6 dof),
  averaged over the episodes, lies inside the two-sided 95 % chi-square band (and the median);
* the scripted policy's mean distance to its slot over the last quarter of the episodes.

``--json out.json`` writes the figures.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.estimation.consistency import chi2_band
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, make_scenario
from uav_pursuit_env.world import PursuitWorld

SETTLE = 5.0  # s
SEED = 10_000  # the evaluation table's (baselines.episodes.TEST_SEED)


def measure(episodes: int, loss: float) -> dict:
    faults = FaultConfig(links=LinkFaults(loss=loss)) if loss else None
    sc = make_scenario("cooperative", obs_mode="estimate", faults=faults)
    world = PursuitWorld(sc, episodes)
    world.seed(SEED)
    obs, policy = world.reset(), ScriptedPolicy(sc)
    nees, held, distance = [], [], []
    for _ in range(sc.max_steps):
        obs, *_, info = world.step(policy.act_batch(obs))
        nees.append(info.target_nees.copy())
        held.append(world.filters.target_started.copy())
        distance.append(info.distance_to_slot.copy())
    first = int(round(SETTLE / sc.dt))
    nees, held, distance = np.array(nees)[first:], np.array(held)[first:], np.array(distance)
    lo, hi = chi2_band(6, episodes)
    chasers = []
    for i in range(sc.n_chasers):
        avg = np.nanmean(nees[:, :, i], axis=1)
        chasers.append({"held": float(held[:, :, i].mean()),
                        "coverage": float(np.mean((avg >= lo) & (avg <= hi))),
                        "above": float(np.mean(avg > hi)), "median_nees": float(np.nanmedian(avg))})
    quarter = distance[3 * len(distance) // 4 :]
    return {"loss": loss, "episodes": episodes, "band": [lo, hi], "chasers": chasers,
            "last_quarter_distance": float(quarter.mean()), "repairs": int(world.filters.repairs)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = p.parse_args(argv)
    results = [measure(args.episodes, loss) for loss in (0.0, 0.2)]
    for r in results:
        print(f"\ncooperative, estimate mode, {r['episodes']} episodes, {100 * r['loss']:.0f} % packet loss "
              f"(NEES band {r['band'][0]:.2f}..{r['band'][1]:.2f}):")
        print("  chaser | held after 5 s | NEES coverage | above | median NEES")
        for i, c in enumerate(r["chasers"]):
            print(f"  {i:6d} | {100 * c['held']:13.1f} % | {100 * c['coverage']:12.1f} % | {100 * c['above']:4.1f} % | "
                  f"{c['median_nees']:.2f}")
        print(f"  scripted policy, last-quarter distance to slot: {r['last_quarter_distance']:.3f} m; "
              f"filter repairs: {r['repairs']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
