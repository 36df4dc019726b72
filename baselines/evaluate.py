"""Policies side by side on fixed held-out seeds: ``python -m baselines.evaluate``.

::

    python -m baselines.evaluate --policy scripted random runs/ppo/final_model.zip runs/mappo/final_model.pt \\
        --scenario cooperative --obs-mode estimate --episodes 20 [--plot d.png] [--video out.gif]

Every policy flies the same batch of episodes seeded with ``seed`` (default
:data:`~baselines.episodes.TEST_SEED`, never used by training); :mod:`baselines.episodes` runs
them and defines the metrics. The evaluation set is fixed by ``(seed, episodes)``. The table gives
mean +- std over the episodes.

Policies are anything with ``act_batch(obs (B, N, D)) -> actions (B, N, A)`` and ``reset()``: by
name, ``scripted`` (:class:`~uav_pursuit_env.control.scripted.ScriptedPolicy`) and ``random``
(:class:`RandomPolicy`), or a model saved by a learner -- an SB3 ``.zip``, a MAPPO/IPPO ``.pt``,
an RLlib checkpoint directory, whatever a learner of :mod:`baselines.learners` reads. A saved
model brings its own env settings (its episode length); its observation layout must match the
evaluated scenario.

Monte Carlo over many episodes: ``--chunk-size K`` splits each policy's episodes into batches of
``K``, run as independent tasks on ``--backend local`` (``--jobs`` processes) or ``--backend ray``
(Ray tasks; ``--address`` joins a cluster). Episode ``j`` is seeded ``seed + j`` however the
episodes are split, so the numbers never depend on the backend or the number of workers, and the
scripted policy's not on the chunk size either.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uav_pursuit_env.checks import atomic_path, atomic_write, output_file, positive_int
from uav_pursuit_env.control.scripted import ScriptedPolicy, message_dim_for
from uav_pursuit_env.experiments.backends import BACKENDS, init_ray, run_tasks
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, PRESETS, Scenario, make_scenario
from uav_pursuit_env.sim.actions import COMMAND_DIM
from uav_pursuit_env.sim.agents import agent_names
from uav_pursuit_env.sim.observations import ObsMode
from uav_pursuit_env.sim.targets import TARGET_PROGRAMS, AgentTarget

from . import learners
from .episodes import CAPTURE_RADIUS, TEST_SEED, Evaluation, evaluate
from .policy import BatchPolicy

#: (key, column header, format); the order of the table's columns.
METRICS: tuple[tuple[str, str, str], ...] = (
    ("return", "return", "{:.1f}"),
    ("mean_distance", "mean dist (m)", "{:.2f}"),
    ("last_quarter_distance", "last-quarter dist (m)", "{:.3g}"),
    ("final_distance", "final dist (m)", "{:.3g}"),
    ("capture", "capture frac", "{:.2f}"),
    ("effort", "effort", "{:.3f}"),
    ("collisions", "collisions", "{:.2f}"),
    ("crashes", "crashes", "{:.2f}"),
    ("length", "length", "{:.0f}"),
)
#: Metrics where larger is better (the others: smaller is better).
HIGHER_IS_BETTER = frozenset({"return", "capture", "length"})


class RandomPolicy(BatchPolicy):
    """Uniform random actions in ``[-1, 1]^A`` from a seeded generator (the lower reference)."""

    def __init__(self, source: Any, seed: int = 0) -> None:
        scenario = source if isinstance(source, Scenario) else getattr(getattr(source, "unwrapped", source), "scenario", None)
        if not isinstance(scenario, Scenario):
            raise TypeError(f"RandomPolicy needs a Scenario or an env with a .scenario, got {type(source).__name__}")
        self.n = scenario.n_chasers
        self.action_dim = COMMAND_DIM + scenario.message_dim
        self.agents = agent_names(self.n)
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Restart the generator, so that every evaluation draws the same actions."""
        self.rng = np.random.default_rng(self.seed)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.ndim != 3 or obs.shape[1] != self.n:
            raise ValueError(f"obs must have shape (B, {self.n}, D), got {obs.shape}")
        return self.rng.uniform(-1.0, 1.0, (obs.shape[0], self.n, self.action_dim)).astype(np.float32)


def ranking(evaluations: Sequence[Evaluation], metric: str = "return") -> list[str]:
    """Policy names ordered best first by the mean of ``metric``."""
    if metric not in {k for k, _, _ in METRICS}:
        raise ValueError(f"metric must be one of {[k for k, _, _ in METRICS]}, got {metric!r}")
    sign = -1.0 if metric in HIGHER_IS_BETTER else 1.0
    return [e.name for e in sorted(evaluations, key=lambda e: sign * float(np.mean(e.metrics[metric])))]


def format_table(evaluations: Sequence[Evaluation]) -> str:
    """A Markdown table, one row per policy, of mean +- std over episodes for every metric."""
    header = "| policy | " + " | ".join(h for _, h, _ in METRICS) + " |"
    rule = "|---|" + "---|" * len(METRICS)
    rows = [header, rule]
    for e in evaluations:
        s = e.summary()
        cells = [f"{fmt.format(s[k][0])} ± {fmt.format(s[k][1])}" for k, _, fmt in METRICS]
        rows.append(f"| {e.name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


# ---------------------------------------------------------------------------------------------
# policies by name
# ---------------------------------------------------------------------------------------------
def load(spec: str, scenario: str = DEFAULT_SCENARIO, seed: int = 0, device: str = "cpu",
         **overrides: Any) -> tuple[str, Any, dict[str, Any]]:
    """``(name, policy, env_overrides)`` for ``"scripted"``, ``"random"`` or the path of a saved model.

    ``env_overrides`` are the scenario overrides to evaluate the policy with: ``overrides``, updated for a
    saved model with those it was trained with (its episode length; its observation mode, broadcast
    width and team size, which shape its observations, unless ``overrides`` name them), and for the
    scripted policy with
    the broadcast width its consensus needs where the scenario has none (``truth`` mode,
    ``fusion="none"``: the same physics, reward and episodes). A model whose observation layout
    differs from the scenario's raises ``ValueError``.
    """
    sc = make_scenario(scenario, **overrides)
    if spec == "scripted":  # on the broadcast its consensus needs (control.scripted.message_dim_for)
        needed = message_dim_for(sc)
        if needed != sc.message_dim:
            overrides = {**overrides, "message_dim": needed}
            sc = make_scenario(scenario, **overrides)
        return "scripted", ScriptedPolicy(sc), dict(overrides)
    if spec == "random":
        return "random", RandomPolicy(sc, seed), dict(overrides)
    try:
        learner = learners.reader(spec)
    except ValueError as exc:
        raise ValueError(f"policy must be 'scripted', 'random' or a saved model: {exc}") from None
    trained = learner.inspect(Path(spec)).scenario  # evaluated in the mode, broadcast and team it was trained with
    if "obs_mode" not in overrides:
        overrides = {**overrides, "obs_mode": ObsMode(trained.obs_mode).value}
    if "n_chasers" not in overrides and trained.n_chasers != sc.n_chasers:
        overrides = {**overrides, "n_chasers": trained.n_chasers}
    sc = make_scenario(scenario, **overrides)
    same_mode = ObsMode(sc.obs_mode) is ObsMode(trained.obs_mode)  # (in another, the layout check says why)
    if same_mode and "message_dim" not in overrides and sc.message_dim != trained.message_dim:
        overrides = {**overrides, "message_dim": trained.message_dim}
        sc = make_scenario(scenario, **overrides)
    policy = learner.load_policy(Path(spec), scenario=sc, device=device)
    return policy.name, policy, {**overrides, **policy.overrides}


def load_target(spec: str, scenario: str = "pursuit_evasion", device: str = "cpu", **overrides: Any) -> Any:
    """The target agent's policy a learner saved at ``spec`` (``train.py --team target``), checked
    against ``scenario`` (whose target must be an agent); a ``ValueError`` naming ``--target`` otherwise."""
    try:
        learner = learners.reader(spec)
    except ValueError as exc:
        raise ValueError(f"--target must be a target program {TARGET_CHOICES} or a saved target agent's model: "
                         f"{exc}") from None
    # the team first, unchecked against the scenario: a chasers' model is refused as one, not by its layout
    if getattr(learner.load_policy(Path(spec), device=device), "team", "chasers") != "target":
        raise ValueError(f"--target {spec!r} is a chasers' policy; a saved target is a `train.py --team target` model")
    return learner.load_policy(Path(spec), scenario=make_scenario(scenario, **overrides), device=device)


def _trained_scenario(target: str) -> str:
    """The scenario the saved ``--target`` was trained on."""
    try:
        return learners.reader(target).inspect(Path(target)).scenario.name
    except ValueError as exc:
        raise ValueError(f"--target must be a target program {TARGET_CHOICES} or a saved target agent's model: "
                         f"{exc}") from None


def _evaluate_chunk(spec: str, scenario: str, episodes: int, seed: int, capture_radius: float, device: str,
                    overrides: dict[str, Any], target: str | None = None) -> Evaluation:
    """One task of :func:`evaluate_many`: load ``spec`` (and the ``target`` agent's saved policy, if
    any) and evaluate it on one batch of episodes (a network policy acts on one torch thread,
    :func:`baselines.policy.one_torch_thread`, so a task's numbers do not depend on the worker it ran on)."""
    name, policy, env_overrides = load(spec, scenario, device=device, **overrides)
    evader = None if target is None else load_target(target, scenario, device, **env_overrides)
    return evaluate(policy, scenario, episodes, seed, capture_radius, name=name, target=evader, **env_overrides)


def chunks(episodes: int, chunk_size: int | None) -> list[int]:
    """Episode counts of the batches ``episodes`` is split into (all in one when ``chunk_size`` is None)."""
    episodes = positive_int("episodes", episodes)
    size = episodes if chunk_size is None else positive_int("chunk_size", chunk_size)
    return [min(size, episodes - start) for start in range(0, episodes, size)]


def evaluate_many(specs: Sequence[str], scenario: str = DEFAULT_SCENARIO, episodes: int = 20, seed: int = TEST_SEED,
                  capture_radius: float = CAPTURE_RADIUS, chunk_size: int | None = None, backend: str = "local",
                  jobs: int = 1, address: str | None = None, device: str = "cpu", target: str | None = None,
                  **overrides: Any) -> list[Evaluation]:
    """:func:`evaluate` every policy of ``specs`` (names or saved-model paths, see :func:`load`) as
    independent tasks on ``backend`` (see :func:`uav_pursuit_env.experiments.backends.run_tasks`);
    in a pursuit-evasion game against the target agent's saved policy ``target`` (:func:`load_target`).

    Each policy's ``episodes`` are split into batches of ``chunk_size``; the batch that starts at
    episode ``j`` is seeded ``seed + j``, so episode ``j`` is the episode ``evaluate(policy, ...,
    seed)`` runs at ``j`` however they are split (docs/dissertation.md#seeding). The results never
    depend on the backend or ``jobs``; a policy that acts on each episode alone (the scripted one)
    gives the same numbers for any ``chunk_size``, while a random policy's draws and a network's
    batched arithmetic follow the batch.
    Saved models are loaded inside the tasks: on a cluster, their paths must be readable by the workers.
    """
    sizes = chunks(episodes, chunk_size)
    starts = np.cumsum([0] + sizes[:-1])
    tasks = [(spec, scenario, n, seed + int(start), capture_radius, device, dict(overrides), target)
             for spec in specs for start, n in zip(starts, sizes)]
    if backend == "ray":
        init_ray(address, num_cpus=jobs, py_modules=[Path(__file__).resolve().parent])
    parts = run_tasks(_evaluate_chunk, tasks, backend, jobs, address)
    evaluations = []
    for i in range(len(specs)):
        own = parts[i * len(sizes): (i + 1) * len(sizes)]
        name = own[0].name
        same = [e.name for e in parts[:: len(sizes)]].count(name)
        evaluations.append(Evaluation.concatenate(own, name if same == 1 else f"{name} ({i})"))
    return evaluations


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
def plot_distance(evaluations: Sequence[Evaluation], path: str | Path) -> Path:
    """Distance to slot against time (median over episodes, 25-75 % band), log scale, one line per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for e in evaluations:
        dt = 0.05
        t = np.arange(e.distance.shape[1]) * dt
        with np.errstate(all="ignore"):
            med = np.nanmedian(e.distance, axis=0)
            lo, hi = np.nanpercentile(e.distance, [25, 75], axis=0)
        (line,) = ax.plot(t, med, label=e.name)
        ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance to slot (m), mean over chasers")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return _save_figure(fig, path)


def _save_figure(fig: Any, path: str | Path) -> Path:
    """Write a matplotlib figure atomically (its format from ``path``'s suffix) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    try:
        with atomic_path(path) as temp:
            fig.savefig(temp, dpi=120)
    finally:
        plt.close(fig)
    return path


def plot_learning_curves(runs: Sequence[str | Path], path: str | Path,
                         references: Sequence[Evaluation] = ()) -> Path:
    """Validation return and last-quarter distance against timesteps for training runs.

    ``runs`` are train.py log directories (each holds ``evaluations.json``, written by its eval
    callback); ``references`` (e.g. random and scripted evaluations) are drawn as horizontal lines.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for run in runs:
        file = Path(run) / "evaluations.json"
        if not file.is_file():
            raise FileNotFoundError(f"{str(file)!r} not found: is {str(run)!r} a train.py log directory?")
        log = json.loads(file.read_text())
        steps = np.asarray(log["timesteps"])
        for ax, key in zip(axes, ("return", "last_quarter_distance")):
            mean = np.asarray(log[key]["mean"])
            std = np.asarray(log[key]["std"])
            (line,) = ax.plot(steps, mean, marker="o", ms=3, label=log.get("label", Path(run).name))
            ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.15)
    for ref in references:
        s = ref.summary()
        for ax, key in zip(axes, ("return", "last_quarter_distance")):
            ax.axhline(s[key][0], ls="--", lw=1, color="k" if ref.name == "scripted" else "gray", label=ref.name)
    axes[0].set_ylabel("validation return (per agent)")
    axes[0].set_yscale("symlog", linthresh=100)
    axes[1].set_ylabel("last-quarter distance to slot (m)")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("agent timesteps")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return _save_figure(fig, path)


def record_video(policy: Any, path: str | Path, scenario: str | Scenario = DEFAULT_SCENARIO, seed: int = TEST_SEED,
                 **overrides: Any) -> Path:
    """One episode (ParallelEnv seeded with ``seed``) of ``policy`` as a GIF/MP4 (see ``render.record_episode``).

    The policy sees the world's float64 observations, as in :func:`evaluate`."""
    import uav_pursuit_env
    from uav_pursuit_env.envs.render import record_episode

    env = uav_pursuit_env.parallel_env(scenario, render_mode="rgb_array", obs_dtype="float64", **overrides)
    try:
        if callable(getattr(policy, "reset", None)):
            policy.reset()
        return record_episode(env, policy, path, seed=seed)
    finally:
        env.close()


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------
#: ``--target``: the named target programs (a target agent needs a policy to fly it).
TARGET_CHOICES = sorted(name for name, program in TARGET_PROGRAMS.items() if program is not AgentTarget)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m baselines.evaluate", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", nargs="+", action="extend", metavar="{scripted,random,SAVED_MODEL}",
                   help="policies to compare, in table order, by name or as a saved model (a learner's .zip, .pt "
                        "or RLlib checkpoint directory); repeatable (default: scripted random)")
    p.add_argument("--scenario", default=None, choices=sorted(PRESETS),
                   help=f"default: {DEFAULT_SCENARIO}, or the scenario a saved --target was trained on")
    p.add_argument("--obs-mode", choices=[mode.value for mode in ObsMode], default=None,
                   help="observation mode (default: a saved model's, else the scenario's)")
    p.add_argument("--n-chasers", type=int, default=None,
                   help="team size (make_scenario's n_chasers; default: the scenario's): a policy trained on a layout "
                        "that bounds its neighbour slots (the swarm task) flies any team")
    p.add_argument("--target", default=None, metavar="{" + ",".join(TARGET_CHOICES) + ",SAVED_TARGET}",
                   help="the target the chasers face: a target program (default: the scenario's; the heuristic "
                        "evader is 'evasive') or a target agent's model saved by `train.py --team target`")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=TEST_SEED, help=f"seed of the evaluation episodes (default {TEST_SEED})")
    p.add_argument("--capture-radius", type=float, default=CAPTURE_RADIUS)
    p.add_argument("--device", default="cpu")
    p.add_argument("--chunk-size", type=int, default=None,
                   help="episodes per task (default: all of a policy's episodes in one batch); episode j is seeded seed+j")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="where the tasks run: local processes or Ray tasks (the ray extra)")
    p.add_argument("--jobs", type=int, default=None,
                   help="local worker processes, or the CPUs of a new local Ray instance (default: 1 local, all cores ray)")
    p.add_argument("--address", default=None,
                   help="with --backend ray: join this cluster ('auto' after `ray start --head`, or ray://host:10001)")
    p.add_argument("--json", type=Path, help="write the results (summary and per-episode values) as JSON")
    p.add_argument("--markdown", type=Path, help="write the table as Markdown")
    p.add_argument("--plot", type=Path, help="write a distance-to-slot figure (PNG)")
    p.add_argument("--curves", nargs="+", type=Path, metavar="RUN_DIR",
                   help="train.py log directories: also plot their learning curves (to --curves-plot)")
    p.add_argument("--curves-plot", type=Path, default=Path("learning_curves.png"))
    p.add_argument("--video", type=Path, help="record one episode per policy (out.gif -> out_<policy>.gif)")
    return p


def _default_obs_mode(policies: Sequence[str]) -> str | None:
    """The observation mode of the first saved model among ``policies`` (None: there is none)."""
    for spec in policies:
        if spec not in ("scripted", "random"):
            scenario = learners.reader(spec).inspect(Path(spec)).scenario
            return ObsMode(scenario.obs_mode).value
    return None


def check_outputs(args: argparse.Namespace) -> None:
    """Every output path of the command line, checked before the first episode: its directory
    exists (nothing is created) and takes a new file; ``--video`` also by its suffix; the
    ``--curves`` run directories hold their ``evaluations.json``."""
    from uav_pursuit_env.envs.render import video_path

    for flag, out in (("--json", args.json), ("--markdown", args.markdown), ("--plot", args.plot),
                      ("--curves-plot", args.curves and args.curves_plot)):
        if out:
            output_file(flag, out)
    if args.video:
        video_path(args.video, "--video")
    for run in args.curves or ():
        if not (Path(run) / "evaluations.json").is_file():
            raise ValueError(f"--curves {str(run)!r} holds no evaluations.json: is it a train.py log directory?")


def main(argv: Sequence[str] | None = None) -> list[Evaluation]:
    parser = _parser()
    args = parser.parse_args(argv)
    args.policy = args.policy or ["scripted", "random"]
    try:
        if args.address is not None and args.backend != "ray":
            raise ValueError("--address needs --backend ray")
        jobs = positive_int("--jobs", args.jobs if args.jobs is not None else (os.cpu_count() or 1) if args.backend == "ray"
                            else 1)
        chunks(args.episodes, args.chunk_size)
        check_outputs(args)
        obs_mode = args.obs_mode or _default_obs_mode(args.policy)
        overrides = {} if obs_mode is None else {"obs_mode": obs_mode}
        if args.n_chasers is not None:
            overrides["n_chasers"] = args.n_chasers
        evader = None if args.target is None or args.target in TARGET_CHOICES else args.target
        if evader is None and args.target is not None:
            overrides["target_program"] = args.target
        if args.scenario is None:
            args.scenario = DEFAULT_SCENARIO if evader is None else _trained_scenario(evader)
        if evader is not None:  # the game as the target was trained on it (its episode length), unless told otherwise
            overrides = {**load_target(evader, args.scenario, args.device).overrides, **overrides}
        loaded = [load(spec, args.scenario, device=args.device, **overrides) for spec in args.policy]
        if evader is not None:
            load_target(evader, args.scenario, args.device, **loaded[0][2])
            if args.video:
                raise ValueError("--video records the chasers against a target program; not against a saved --target")
    except (ValueError, OSError, TypeError, RuntimeError, ImportError) as exc:
        parser.error(str(exc))
    evaluations = evaluate_many(args.policy, args.scenario, args.episodes, args.seed, args.capture_radius,
                                args.chunk_size, args.backend, jobs, args.address, args.device, evader, **overrides)
    table = format_table(evaluations)
    settings = evaluations[0].settings
    print(f"scenario {settings['scenario']!r}, obs_mode {str(settings['obs_mode'])!r}, {args.episodes} episodes, "
          f"seed {args.seed}, chunk size {args.chunk_size or args.episodes}, capture radius {args.capture_radius} m")
    print(table)
    if args.markdown:
        atomic_write(args.markdown, table + "\n")
    if args.json:
        atomic_write(args.json, json.dumps([e.to_dict() for e in evaluations], indent=1))
    if args.plot:
        print(f"wrote {plot_distance(evaluations, args.plot)}")
    if args.curves:
        refs = [e for e in evaluations if e.name in ("random", "scripted")]
        print(f"wrote {plot_learning_curves(args.curves, args.curves_plot, refs)}")
    if args.video:
        for (name, policy, env_overrides), e in zip(loaded, evaluations):
            out = args.video.with_name(f"{args.video.stem}_{e.name.replace(' ', '_')}{args.video.suffix}")
            print(f"wrote {record_video(policy, out, args.scenario, args.seed, **env_overrides)}")
    return evaluations


if __name__ == "__main__":
    main(sys.argv[1:])
