"""Chaser policies against target policies: the pursuit-evasion game's evaluation matrix.

Run ``python benchmarks/evaluation_matrix.py --chasers scripted RUN/final_model.zip ...`` (about a
minute per cell in estimate mode on one core; ``--quick``: 2 episodes of 60 steps). Rows are the
chaser policies (``scripted``, or any model ``baselines.evaluate`` loads), columns the targets they
face on the default cooperative task: the dissertation's constant input (Sections 3.1-4.3), the
task's random piecewise-constant schedule, the heuristic evader (``EvasiveTarget``, which flees
the nearest chasers at 16 m/s), and, with ``--evader POLICY ...``, a target agent of the
pursuit-evasion game (``AgentTarget``) flown by ``POLICY``: ``hold`` (level at the top of its
speed band), ``weave`` (full-rate turns, reversed every 4 s) or a learned evader (a model saved
by ``train.py --team target``).

Each cell flies the same 20 held-out episodes (seed 10000) and gives the chasers' last-quarter
distance to their slots (m, mean ± std over the episodes) and the fraction of chaser-steps within
the capture radius (2 m of the slot). ``--json out.json`` writes every figure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the repo-only baselines package

from baselines.episodes import TEST_SEED, evaluate  # noqa: E402
from baselines.evaluate import load, load_target  # noqa: E402
from uav_pursuit_env.sim.targets import THESIS_INPUT, EvasiveTarget, RandomTarget  # noqa: E402

#: The target programs of the matrix's columns: (column, the ``target_program`` of the default task).
PROGRAMS: tuple[tuple[str, Any], ...] = (
    ("thesis constant input", THESIS_INPUT),
    ("random schedule", RandomTarget()),
    ("heuristic evasive", EvasiveTarget()),
)
QUICK = {"episodes": 2, "max_steps": 60}


class HoldEvader:
    """A target agent's policy: the top of its speed band, level, every step."""

    name = "hold"

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.tile([1.0, 0.0, 0.0], (len(obs), 1))


class WeavingEvader:
    """A target agent's policy: full speed and full-rate turns, reversed every ``period`` steps."""

    name = "weave"

    def __init__(self, period: int = 80) -> None:
        self.period, self.steps = period, 0

    def reset(self) -> None:
        self.steps = 0

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        side = 1.0 if (self.steps // self.period) % 2 == 0 else -1.0
        self.steps += 1
        return np.tile([1.0, side, 0.0], (len(obs), 1))


#: Target-agent policies by name (``--evader``).
EVADERS: dict[str, Callable[[], Any]] = {"hold": HoldEvader, "weave": WeavingEvader}


def cell(chasers: str, episodes: int, max_steps: int | None, target: Any = None, **scenario: Any) -> dict[str, Any]:
    """One cell: ``chasers`` (a ``baselines.evaluate`` spec) on ``episodes`` held-out episodes."""
    overrides = dict(scenario, **({} if max_steps is None else {"max_steps": max_steps}))
    name = overrides.pop("scenario", "cooperative")
    label, policy, env = load(chasers, name, **overrides)
    result = evaluate(policy, name, episodes, TEST_SEED, name=label, target=target, **env)
    lq, capture = result.metrics["last_quarter_distance"], result.metrics["capture"]
    return {"chasers": label, "last_quarter_distance": [float(np.mean(lq)), float(np.std(lq))],
            "capture": float(np.mean(capture)), "collisions": float(np.mean(result.metrics["collisions"]))}


def evader(spec: str) -> tuple[str, Any]:
    """A column's header and target-agent policy: a policy of :data:`EVADERS` by name, or a learned
    evader's saved model."""
    if spec in EVADERS:
        return f"target agent: {spec}", EVADERS[spec]()
    return f"learned evader ({Path(spec).parent.name})", load_target(spec)


def matrix(chasers: Sequence[str], evaders: Sequence[str], episodes: int, max_steps: int | None) -> dict[str, Any]:
    """Every chaser policy against every target column: ``{"columns", "rows": {spec: [cell, ...]}}``."""
    agents = [evader(spec) for spec in evaders]
    columns = [name for name, _ in PROGRAMS] + [name for name, _ in agents]
    rows = {}
    for spec in chasers:
        cells = [cell(spec, episodes, max_steps, target_program=program) for _, program in PROGRAMS]
        cells += [cell(spec, episodes, max_steps, target=policy, scenario="pursuit_evasion") for _, policy in agents]
        rows[spec] = cells
        print(f"[matrix] {spec}: " + "; ".join(f"{c}: {x['last_quarter_distance'][0]:.3g} m"
                                                for c, x in zip(columns, cells)), flush=True)
    return {"columns": columns, "rows": rows, "episodes": episodes, "seed": TEST_SEED, "max_steps": max_steps}


def render(results: dict[str, Any]) -> str:
    """The matrix as Markdown: a cell is the last-quarter distance (m) and the capture fraction."""
    head = "| chasers \\ target | " + " | ".join(results["columns"]) + " |"
    rule = "|---" * (len(results["columns"]) + 1) + "|"
    lines = [head, rule]
    for spec, cells in results["rows"].items():
        shown = [f"{c['last_quarter_distance'][0]:.3g} ± {c['last_quarter_distance'][1]:.2g} m, {c['capture']:.2f}"
                 for c in cells]
        run = f" ({Path(spec).parent.name})" if Path(spec).is_file() else ""  # tells training seeds apart
        lines.append(f"| {cells[0]['chasers']}{run} | " + " | ".join(shown) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="python benchmarks/evaluation_matrix.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--chasers", nargs="+", default=["scripted"], metavar="POLICY",
                   help="chaser policies: scripted or saved models (default: scripted)")
    p.add_argument("--evader", nargs="*", default=[], metavar="{" + ",".join(sorted(EVADERS)) + ",SAVED_TARGET}",
                   help="target-agent policies of the pursuit-evasion game to add as columns: by name, or a model "
                        "saved by train.py --team target")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--quick", action="store_true", help="2 episodes of 60 steps: the whole path, not a measurement")
    p.add_argument("--json", type=Path, help="write the matrix as JSON")
    args = p.parse_args(argv)
    episodes, max_steps = (QUICK["episodes"], QUICK["max_steps"]) if args.quick else (args.episodes, None)
    start = time.time()
    results = matrix(args.chasers, args.evader, episodes, max_steps)
    results["minutes"] = round((time.time() - start) / 60, 1)
    print(render(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()
