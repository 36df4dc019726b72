"""Target estimation on the default task: who holds an estimate, how consistent it is, and what the
scripted policy makes of it.

Run ``python benchmarks/target_estimation.py`` (about a minute). For the ``cooperative`` task
in ``estimate`` mode (topology 1: only chaser 0 is pinned and measures; the others hold what
fusion over the links gives them, docs/dissertation.md#fusion) -- fault-free, with 20 % i.i.d.
packet loss, and with chaser 1's radio failing at 5 s (its estimate then predicts without
information; the figures over the 10 s after the failure, docs/estimation.md#long-predictions) --
on ``--blocks`` seed blocks of ``--episodes`` episodes each (block ``b``: the episodes seeded
``10 000 + b * episodes`` on, the first block the evaluation table's, ``baselines.evaluate``), per
chaser and block:

* ``held``: the share of steps in the window (after the first 5 s) at which each chaser holds a
  target estimate;
* ``coverage``: the share of those steps at which the NEES of its ``[p, v]`` estimate (6 dof),
  averaged over the episodes, lies inside the two-sided 95 % chi-square band (and the median);
* the scripted policy's mean distance to its slot over the last quarter of the episodes;

and across the blocks the mean, the sample standard deviation and the worst block of each.
Coverage is per chaser, never pooled: the fused chasers' errors are strongly correlated (they
share the pinned chaser's information), so pooled samples are not independent and a pooled band
would be too narrow. ``--json out.json`` writes the figures.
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
#: The radio failure measured, and the window after it (s).
RADIO_FAILURE = (1, 5.0)
RADIO_WINDOW = 10.0
#: (label, link faults, window (s)): the table's rows.
CASES = (
    ("fault-free", None, (SETTLE, None)),
    ("20 % packet loss", LinkFaults(loss=0.2), (SETTLE, None)),
    (f"chaser {RADIO_FAILURE[0]}'s radio fails at {RADIO_FAILURE[1]:g} s, the {RADIO_WINDOW:g} s after",
     LinkFaults(radio_failures=(RADIO_FAILURE,)), (RADIO_FAILURE[1], RADIO_FAILURE[1] + RADIO_WINDOW)),
)


def measure(episodes: int, links: LinkFaults | None, window: tuple[float, float | None], seed: int = SEED) -> dict:
    """One seed block: ``episodes`` episodes seeded ``seed`` on, with ``links`` faults; the
    estimation figures over ``window`` (s; ``None``: to the end)."""
    faults = FaultConfig(links=links) if links is not None else None
    sc = make_scenario("cooperative", obs_mode="estimate", faults=faults)
    world = PursuitWorld(sc, episodes)
    world.seed(seed)
    obs, policy = world.reset(), ScriptedPolicy(sc)
    nees, held, distance = [], [], []
    for _ in range(sc.max_steps):
        obs, *_, info = world.step(policy.act_batch(obs))
        nees.append(info.target_nees.copy())
        held.append(world.filters.target_started.copy())
        distance.append(info.distance_to_slot.copy())
    first, last = (None if w is None else int(round(w / sc.dt)) for w in window)
    nees, held, distance = np.array(nees)[first:last], np.array(held)[first:last], np.array(distance)
    lo, hi = chi2_band(6, episodes)
    chasers = []
    for i in range(sc.n_chasers):
        avg = np.nanmean(nees[:, :, i], axis=1)
        chasers.append({"held": float(held[:, :, i].mean()),
                        "coverage": float(np.mean((avg >= lo) & (avg <= hi))),
                        "above": float(np.mean(avg > hi)), "median_nees": float(np.nanmedian(avg))})
    quarter = distance[3 * len(distance) // 4 :]
    return {"episodes": episodes, "seed": seed, "window": list(window), "band": [lo, hi], "chasers": chasers,
            "last_quarter_distance": float(quarter.mean()), "repairs": int(world.filters.repairs)}


#: The per-chaser figures summarised across blocks; the worst block is the lowest for coverage and
#: held, the highest for the others.
CHASER_KEYS = ("held", "coverage", "above", "median_nees")


def across_blocks(blocks: list[dict]) -> dict:
    """Mean, sample std (0 for one block) and worst block of every figure of ``blocks``."""
    def stats(values: list[float], worst) -> dict:
        v = np.asarray(values, dtype=float)
        return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0, "worst": float(worst(v))}

    n = len(blocks[0]["chasers"])
    chasers = [{key: stats([b["chasers"][i][key] for b in blocks], np.min if key in ("held", "coverage") else np.max)
                for key in CHASER_KEYS} for i in range(n)]
    return {"chasers": chasers,
            "last_quarter_distance": stats([b["last_quarter_distance"] for b in blocks], np.max),
            "repairs": int(sum(b["repairs"] for b in blocks))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20, help="episodes per seed block")
    p.add_argument("--blocks", type=int, default=3, help="seed blocks (Monte Carlo spread)")
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = p.parse_args(argv)
    results = []
    for label, links, window in CASES:
        blocks = [measure(args.episodes, links, window, SEED + b * args.episodes) for b in range(args.blocks)]
        results.append({"links": label, "episodes": args.episodes, "band": blocks[0]["band"], "blocks": blocks,
                        **across_blocks(blocks)})
    for r in results:
        print(f"\ncooperative, estimate mode, {len(r['blocks'])} blocks of {r['episodes']} episodes, "
              f"{r['links']} (NEES band {r['band'][0]:.2f}..{r['band'][1]:.2f}):")
        print("  block | chaser | held after 5 s | NEES coverage | above | median NEES")
        for b in r["blocks"]:
            for i, c in enumerate(b["chasers"]):
                print(f"  {b['seed']:5d} | {i:6d} | {100 * c['held']:13.1f} % | {100 * c['coverage']:12.1f} % | "
                      f"{100 * c['above']:4.1f} % | {c['median_nees']:.2f}")
            print(f"  {b['seed']:5d} | scripted policy, last-quarter distance to slot {b['last_quarter_distance']:.3f} m, "
                  f"filter repairs {b['repairs']}")
        for i, c in enumerate(r["chasers"]):
            cov = c["coverage"]
            print(f"  chaser {i}: coverage {100 * cov['mean']:.1f} +- {100 * cov['std']:.1f} % (worst block "
                  f"{100 * cov['worst']:.1f} %), median NEES {c['median_nees']['mean']:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
