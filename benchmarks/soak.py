"""Soak test: 10^6 agent-steps across random scenarios with faults.

Run ``python benchmarks/soak.py`` (about 5-10 minutes on one core) or ``--agent-steps 100000`` for a
shorter run; ``--json out.json`` writes the counts. Not a CI test (tests/test_soak.py runs a small one).
``--every-fault`` soaks the hardest case instead of random scenarios: the default task in estimate
mode with every link and sensor fault on at once and bang-bang actions (every entry +-1).

Each round draws a scenario from a seeded generator -- 1 to 4 chasers, a random reachable graph or
a switching schedule of sparse members, truth / measurement / estimate mode, onboard or ground
seeker (its site 80-300 m from the target's start), white / colored / range-dependent noise, the random, evasive or Singer target, and random
link and sensor faults (every fault type, probabilities anywhere in [0, 1]) -- and runs a batched
world of B episodes for ``--steps`` periods under the scripted policy (every other round: random
actions in [-1.5, 1.5]), resetting episodes as they end. It counts:

* ``nan`` -- steps with any non-finite observation, reward or diagnostic (target errors only where
  a target estimate exists);
* ``resets`` -- episodes restarted (truncated or terminated);
* ``repairs`` -- covariance repairs of any filter (env-run and policy-run), also split into
  ``repairs_scripted`` / ``repairs_random`` by who flew;
* ``skipped_fusions`` -- covariance intersections that could not be computed and were skipped for
  their period (the chaser kept its own estimate);
* ``exceptions`` -- rounds that raised (the traceback is printed and the soak goes on).

``nan`` and ``exceptions`` must be zero; ``repairs`` and ``skipped_fusions`` are reported (a
random scenario may be hard enough to need them).
"""

from __future__ import annotations

import argparse
import json
import time
import traceback

import numpy as np

from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, NoiseConfig, SensorFaults
from uav_pursuit_env.sim.targets.evasive import EvasiveTarget
from uav_pursuit_env.sim.targets.singer import SingerTarget
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.scenarios import make_scenario, ring_offsets
from uav_pursuit_env.sim.observations import ObsMode
from uav_pursuit_env.sim.sensors import GPS_NOISE_KINDS, NoiseKind, SeekerMode
from uav_pursuit_env.world import PursuitWorld


def random_topology(rng: np.random.Generator, n: int):
    if n == 1 or rng.random() < 0.5:
        return topo.random_connected(n, rng, p=float(rng.random()))
    k = int(rng.integers(2, 4))
    union = topo.random_connected(n, rng, p=0.3).adjacency
    owner = rng.integers(k, size=union.shape)
    members = [topo.Topology(np.where(owner == m, union, 0.0), np.eye(n)[0], require_reachable=False) for m in range(k)]
    dwell = float(rng.uniform(0.2, 3.0))
    return topo.SwitchingTopology(members, [m * dwell for m in range(k)], cyclic=True, period=k * dwell)


def random_links(rng: np.random.Generator, n: int) -> LinkFaults:
    return LinkFaults(
        loss=float(rng.random()), burst_start=float(rng.choice([0.0, 0.02, 0.2])), burst_end=float(rng.uniform(0.01, 1)),
        burst_loss=float(rng.random()), delay=int(rng.integers(0, 8)),
        comm_range=None if rng.random() < 0.5 else float(rng.uniform(5, 200)),
        radio_failures=tuple((a, float(rng.uniform(0, 20))) for a in range(n) if rng.random() < 0.2),
        radio_failure_probability=float(rng.choice([0.0, 0.3])), max_age=float(rng.uniform(0.05, 3.0)),
    )


def random_sensors(rng: np.random.Generator, onboard: bool) -> SensorFaults:
    return SensorFaults(
        dropout=float(rng.random()),
        field_of_view=float(rng.uniform(0.1, np.pi)) if onboard and rng.random() < 0.5 else None,
        max_range=None if rng.random() < 0.5 else float(rng.uniform(5, 200)),
        outlier=float(rng.uniform(0, 0.3)), outlier_scale=float(rng.uniform(1, 100)),
        bias=(float(rng.uniform(-5, 5)), float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.05, 0.05))),
        gps_outage_start=float(rng.uniform(0, 0.2)), gps_outage_end=float(rng.uniform(0.01, 1)),
    )


def random_scenario(rng: np.random.Generator):
    n = int(rng.integers(1, 5))
    mode = ObsMode(rng.choice([m.value for m in ObsMode]))
    seeker = SeekerMode(rng.choice([s.value for s in SeekerMode]))
    links = random_links(rng, n) if n > 1 and rng.random() < 0.8 else None
    sensors = random_sensors(rng, seeker is SeekerMode.ONBOARD) if mode.takes_readings and rng.random() < 0.8 else None
    program = [make_scenario("cooperative").target_program, EvasiveTarget(),
               SingerTarget(sigma=tuple(rng.uniform(0, [3, 3, 1])))][int(rng.integers(3))]
    noise = NoiseConfig(seeker=rng.choice([k.value for k in NoiseKind]),
                        gps=rng.choice([k.value for k in GPS_NOISE_KINDS]),
                        process_variance=(0.0, 0.0, 0.0) if rng.random() < 0.5 else (0.05, 1e-4, 1e-4))
    # a ground site 80-300 m from the target's start, never right below it: at the zenith the
    # azimuth of Eq. 2.9 is singular and the EKFs (the thesis's, not a fault model) can diverge
    bearing, distance = rng.uniform(-np.pi, np.pi), rng.uniform(80, 300)
    site = (distance * np.cos(bearing), distance * np.sin(bearing), 0.0)
    return make_scenario(
        "cooperative", n_chasers=n, topology=random_topology(rng, n), obs_mode=mode, seeker=seeker, noise=noise,
        seeker_site=site,
        offsets=ring_offsets(n, float(rng.uniform(0, 30))), target_program=program, max_steps=int(rng.integers(20, 600)),
        faults=None if links is None and sensors is None else FaultConfig(links=links, sensors=sensors),
    )


def every_fault_scenario(rng: np.random.Generator):
    """The default task in estimate mode with every link and sensor fault on (a random draw of each)."""
    n = 3
    links = random_links(rng, n)
    links = LinkFaults(loss=max(links.loss, 0.05), burst_start=0.02, burst_end=links.burst_end, burst_loss=links.burst_loss,
                       delay=max(links.delay, 1), comm_range=float(rng.uniform(20, 200)),
                       radio_failures=((int(rng.integers(n)), float(rng.uniform(0, 20))),),
                       radio_failure_probability=0.3, max_age=links.max_age)
    sensors = random_sensors(rng, onboard=True)
    sensors = SensorFaults(dropout=max(sensors.dropout, 0.05), field_of_view=float(rng.uniform(0.3, np.pi)),
                           max_range=float(rng.uniform(20, 200)), outlier=max(sensors.outlier, 0.01),
                           outlier_scale=sensors.outlier_scale, bias=sensors.bias,
                           gps_outage_start=max(sensors.gps_outage_start, 0.01), gps_outage_end=sensors.gps_outage_end)
    return make_scenario("cooperative", obs_mode="estimate", seeker="onboard",
                         max_steps=int(rng.integers(200, 600)), faults=FaultConfig(links=links, sensors=sensors))


def finite_info(world: PursuitWorld, info) -> bool:
    for name, value in vars(info).items():
        if value is None:
            continue
        if name in ("target_error", "target_nees"):
            value = value[world.filters.target_started]
        if not np.all(np.isfinite(value)):
            return False
    return True


def soak_round(rng: np.random.Generator, batch: int, steps: int, scripted: bool,
               every_fault: bool = False) -> dict[str, int]:
    """One world of ``batch`` episodes for ``steps`` periods: a random scenario flown by the scripted
    policy or by random actions in [-1.5, 1.5] -- or, ``every_fault``, :func:`every_fault_scenario`
    under the scripted policy or bang-bang actions."""
    scenario = every_fault_scenario(rng) if every_fault else random_scenario(rng)
    world = PursuitWorld(scenario, batch)
    world.seed(int(rng.integers(2**32)))
    policy = ScriptedPolicy(scenario) if scripted else None
    obs = world.reset()
    counts = {"agent_steps": 0, "nan": 0, "resets": 0}
    shape = (batch, world.n, world.action_dim)
    for _ in range(steps):
        if policy is not None:
            actions = policy.act_batch(obs)
        elif every_fault:
            actions = rng.choice([-1.0, 1.0], shape)
        else:
            actions = rng.uniform(-1.5, 1.5, shape)
        obs, rewards, terminated, truncated, info = world.step(actions)
        counts["agent_steps"] += batch * world.n
        if not (np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards)) and finite_info(world, info)):
            counts["nan"] += 1
        done = terminated | truncated
        if np.any(done):
            counts["resets"] += int(done.sum())
            obs = world.reset(done)
    filters = [f for f in (world.filters, getattr(policy, "_filters", None)) if f is not None]
    counts["repairs"] = sum(f.repairs for f in filters)
    counts["skipped_fusions"] = sum(f.skipped_fusions for f in filters)
    counts["scenario"] = describe(scenario)
    return counts


def describe(scenario) -> str:
    """One line: chasers, mode, seeker, target, and which faults are on."""
    faults = []
    if scenario.link_faults is not None:
        lf = scenario.link_faults
        faults.append(f"links(loss {lf.loss:.2f}, burst {lf.burst_start:.2f}, delay {lf.delay}, range {lf.comm_range})")
    if scenario.sensor_faults is not None:
        sf = scenario.sensor_faults
        faults.append(f"sensors(dropout {sf.dropout:.2f}, fov {sf.field_of_view}, glint {sf.outlier:.2f}, "
                      f"gps {sf.gps_outage_start:.2f}/{sf.gps_outage_end:.2f})")
    return (f"N={scenario.n_chasers} {scenario.obs_mode} {scenario.seeker} {scenario.noise.seeker}/{scenario.noise.gps} "
            f"{type(scenario.target_program).__name__} " + (" ".join(faults) or "fault-free"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent-steps", type=float, default=1e6, help="total agent-steps (default 1e6)")
    parser.add_argument("--batch", type=int, default=16, help="episodes per world (default 16)")
    parser.add_argument("--steps", type=int, default=1000, help="periods per round (default 1000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every-fault", action="store_true",
                        help="the default task in estimate mode with every fault on, bang-bang actions")
    parser.add_argument("--json", help="write the counts to this file")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    totals = {"rounds": 0, "agent_steps": 0, "nan": 0, "resets": 0, "repairs": 0, "repairs_scripted": 0,
              "repairs_random": 0, "skipped_fusions": 0, "exceptions": 0}
    start = time.perf_counter()
    while totals["agent_steps"] < args.agent_steps:
        scripted = totals["rounds"] % 2 == 0
        try:
            counts = soak_round(rng, args.batch, args.steps, scripted, args.every_fault)
        except Exception:  # noqa: BLE001 -- counted and printed, the soak goes on
            totals["exceptions"] += 1
            traceback.print_exc()
            counts = {}
        totals["rounds"] += 1
        scenario = counts.pop("scenario", "?")
        for key, value in counts.items():
            totals[key] += value
        totals["repairs_scripted" if scripted else "repairs_random"] += counts.get("repairs", 0)
        print(f"round {totals['rounds']:3d} ({'scripted' if scripted else 'random  '}, repairs {counts.get('repairs', '-')}, "
              f"{scenario}): " + ", ".join(f"{k} {v}" for k, v in totals.items() if k != "rounds")
              + f"  [{time.perf_counter() - start:.0f} s]", flush=True)
    totals["seconds"] = round(time.perf_counter() - start, 1)
    print("\nsoak:", json.dumps(totals))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(totals, fh, indent=2)


if __name__ == "__main__":
    main()
