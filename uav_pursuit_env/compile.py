"""Compile the numba kernels ahead of time: ``python -m uav_pursuit_env.compile``.

numba compiles each kernel on its first call and caches the machine code on disk
(:mod:`.compiled`), so the first episode of a fresh install waits for it. This command pays that
wait up front: for each observation mode it runs one step of the scenario at one episode (the
serial builds; in ``measurement`` mode the scripted policy's filters too, as the README example
runs them) and, where numba has more than one thread, at :data:`THREADED_BATCH` episodes
(the threaded builds of the row-blocked kernels), printing a line per stage. Later processes load
the kernels from the cache; running it again is cheap.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numba
import numpy as np

from .control.scripted import ScriptedPolicy
from .scenarios import PRESETS, make_scenario
from .sim.observations import ObsMode
from .world import PursuitWorld

#: Episodes of the batch that reaches every threaded kernel's ``min_rows`` twice over on its rows.
THREADED_BATCH = 512
#: Steps of each stage: the filters start from the first readings and run from the next ones on.
STEPS = 3


def warm(scenario: str, mode: str, batch: int) -> None:
    """A reset and :data:`STEPS` steps of ``scenario`` in ``mode`` over ``batch`` episodes: the
    scripted policy's actions in ``measurement`` mode (its own filters), zero actions otherwise (the
    env runs the filters of ``estimate`` mode itself)."""
    sc = make_scenario(scenario, obs_mode=mode)
    world = PursuitWorld(sc, batch)
    world.seed(0)
    obs = world.reset()
    policy = ScriptedPolicy(sc) if mode == ObsMode.MEASUREMENT else None
    for _ in range(STEPS):
        actions = np.zeros((batch, sc.n_chasers, world.action_dim)) if policy is None else policy.act_batch(obs)
        obs, *_ = world.step(actions)


def main(argv: Sequence[str] | None = None) -> None:
    modes = [m.value for m in ObsMode]
    parser = argparse.ArgumentParser(prog="python -m uav_pursuit_env.compile", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="cooperative", choices=sorted(PRESETS), help="scenario preset")
    parser.add_argument("--modes", default=",".join(modes), help=f"comma-separated observation modes, of {modes}")
    args = parser.parse_args(argv)
    chosen = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = sorted(set(chosen) - set(modes))
    if unknown or not chosen:
        parser.error(f"--modes must name some of {modes}, got {args.modes!r}")
    batches = [1] + ([THREADED_BATCH] if numba.get_num_threads() > 1 else [])
    stages = [(mode, batch) for mode in chosen for batch in batches]
    start = time.perf_counter()
    for index, (mode, batch) in enumerate(stages, 1):
        began = time.perf_counter()
        warm(args.scenario, mode, batch)
        build = "serial" if batch == 1 else "threaded"
        print(f"[compile] {index}/{len(stages)} {args.scenario}, {mode} mode, {build} kernels: "
              f"{time.perf_counter() - began:.1f} s", file=sys.stderr, flush=True)
    print(f"[compile] done in {time.perf_counter() - start:.1f} s; later runs load the kernels from numba's cache",
          file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
