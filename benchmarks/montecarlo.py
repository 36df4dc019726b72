"""Monte Carlo wall-clock on each backend: one process, local worker processes, Ray tasks.

    python benchmarks/montecarlo.py                     # scripted policy, 64 episodes in chunks of 8
    python benchmarks/montecarlo.py --episodes 256 --chunk-size 16 --jobs 8 --address auto   # a cluster

The same tasks run on every backend (``baselines.evaluate.evaluate_many``: the scripted policy's
episodes split into seeded chunks), the results are checked to be identical, and the table gives
the wall-clock of each and its speed-up over one process. Ray's figure includes its task
scheduling but not its start-up (``ray.init`` is timed apart). Needs the ``ray`` extra for the Ray
row (skipped with a message otherwise).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo-only baselines package

from baselines.evaluate import evaluate_many
from uav_pursuit_env.experiments.backends import init_ray
from uav_pursuit_env.sim.observations import ObsMode


def _timed(**kwargs) -> tuple[float, list]:
    start = time.perf_counter()
    out = evaluate_many(**kwargs)
    return time.perf_counter() - start, out


def _same(a: list, b: list) -> bool:
    return all(x.name == y.name and all(np.array_equal(x.metrics[k], y.metrics[k]) for k in x.metrics)
               for x, y in zip(a, b))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="scripted")
    p.add_argument("--scenario", default="cooperative")
    p.add_argument("--obs-mode", default=ObsMode.ESTIMATE.value, choices=[m.value for m in ObsMode])
    p.add_argument("--episodes", type=int, default=64)
    p.add_argument("--chunk-size", type=int, default=8)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes / Ray CPUs")
    p.add_argument("--address", default=None, help="Ray cluster to join (default: a local instance)")
    args = p.parse_args(argv)
    common = {"specs": [args.policy], "scenario": args.scenario, "episodes": args.episodes,
              "chunk_size": args.chunk_size, "obs_mode": args.obs_mode}
    tasks = -(-args.episodes // args.chunk_size)
    print(f"{args.policy} on {args.scenario!r} ({args.obs_mode}): {args.episodes} episodes in {tasks} tasks of "
          f"<= {args.chunk_size}; {os.cpu_count()} cores here, jobs {args.jobs}")
    rows = []
    _timed(**{**common, "episodes": 1})  # warm-up, untimed: imports and loading the compiled kernels
    serial, reference = _timed(**common)
    rows.append(("local, 1 process", serial, True))
    pooled, out = _timed(**common, jobs=args.jobs)
    rows.append((f"local, {args.jobs} processes", pooled, _same(reference, out)))
    try:
        start = time.perf_counter()
        ray = init_ray(args.address, num_cpus=None if args.address else args.jobs,
                       py_modules=[Path(__file__).resolve().parents[1] / "baselines"])
        startup = time.perf_counter() - start
        cpus = int(ray.cluster_resources().get("CPU", 0))
        # warm the workers up (imports) on one chunk per CPU; the process pool's start-up is counted
        _timed(**{**common, "episodes": args.chunk_size * args.jobs}, backend="ray", jobs=args.jobs, address=args.address)
        remote, out = _timed(**common, backend="ray", jobs=args.jobs, address=args.address)
        rows.append((f"ray, {cpus} CPUs (start-up {startup:.1f} s, not counted)", remote, _same(reference, out)))
        ray.shutdown()
    except ImportError as exc:
        print(f"[skip] ray: {exc}")
    print("\n| backend | wall-clock (s) | speed-up vs 1 process | identical results |\n|---|---|---|---|")
    for name, seconds, same in rows:
        print(f"| {name} | {seconds:.2f} | {serial / seconds:.2f}x | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
