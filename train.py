"""Train a parameter-shared baseline (Stable-Baselines3, TorchRL or RLlib) on the pursuit env and evaluate it.

``python train.py`` trains PPO on the default ``cooperative`` scenario in ``estimate`` observation
mode and evaluates it against the random and the scripted policy on held-out seeds (run times of
every learner's default budget on 2 CPU cores: measured in the README). Examples::

    python train.py                                   # PPO
    python train.py --residual                        # PPO correcting the scripted controller
    python train.py --algo sac --timesteps 400000     # SAC
    python train.py --algo mappo                      # MAPPO on TorchRL: centralised critic on env.state()
    python train.py --algo ippo                       # IPPO on TorchRL: per-agent critics
    python train.py --vec supersuit --timesteps 20000 # the SuperSuit parameter-sharing path
    python train.py --backend rllib                   # RLlib PPO, env runners on a local Ray instance
    python train.py --backend rllib --address auto    # ... on the cluster of `ray start --head`
    python train.py --team target                     # the pursuit-evasion game's evader vs the scripted chasers
    python train.py --self-play 2 --residual          # two rounds: evader, then (residual) chasers against it

The learners (:mod:`baselines.learners`: ``--algo`` and ``--backend``, implied for mappo and ippo)
say in their modules' docstrings how they train and what they save; each declares the options
only it takes (``--vec`` ... of :mod:`baselines.learners.sb3`, ``--address`` ... of
:mod:`baselines.learners.rllib`), and another learner refuses them, naming who takes them.

Why ``estimate`` by default: the policy sees the env-run filters' estimates, what the scripted
controller acts on in that mode, so the learner does the control, not the filtering (``truth``:
noise-free; ``measurement``: a feed-forward network would have to filter raw readings itself).

What makes PPO track: the network sees :func:`egocentric features
<baselines.features.egocentric_features>` of its observation (relative vectors in its heading frame,
implied slot errors in metres and signed-log metres); training adds potential-based shaping
``Phi = -log(1 + d)`` of the true distance to slot (:mod:`baselines.shaping`; ``--shaping log``; it
leaves the optimal policies unchanged and spends the learning signal where precision is won; every
reported return is the env's own); exploration is wide on the speed command and narrow on the others.

A run writes to ``--logdir``: TensorBoard logs (``tb/``), periodic checkpoints (``checkpoints/``),
the validation curve (``evaluations.json``, ``learning_curve.png``), the best validated model
(``best_model.zip`` / ``.pt``), the final model with the config that made it (``final_model.zip``
/ ``.pt``; RLlib: ``checkpoint/``), the final evaluation (``results.json``, ``results.md``:
:mod:`baselines.results`) and the manifest ``run.json`` (command line, config, package versions,
seed, status, start and end times, timesteps; :mod:`baselines.rundir`). Every file is written
atomically (a temporary file, then a rename).

Run directories never lose data. A ``--logdir`` that exists and is not empty is refused, unless
``--resume`` (alone: continue the run it holds, from the most trained of its final model and its
checkpoints, to the timesteps it was started with, with the arguments it was started with; SB3
runs only) or ``--overwrite`` (remove that run's outputs first; a directory holding anything
train.py did not write is refused). The first line printed says which: a new run, a replaced one,
or a resumed one. ``--resume MODEL`` starts a new run from a saved model instead (SB3 ``.zip``,
TorchRL ``.pt``; RLlib runs cannot be resumed, and say why). A run holds the logdir's lock file ``run.lock``: a
second run into it is refused naming the holder, even one started at the same moment.

Ctrl-C stops training at the next step (TorchRL: after the current iteration): the final model and
the evaluation curve so far are saved, the manifest says ``interrupted`` and the command that
resumes the run (or trains on from its model) is printed, quoted for the shell (exit status 130);
a second Ctrl-C exits at once (manifest ``aborted``). An RLlib run is interrupted at once.

Every argument is checked before any work -- before the logdir is created and before the first
episode: algorithm, scenario, hyperparameters (``--hp``: against the algorithm's signature and
ranges), a ``--resume`` model (loaded whole: a damaged file is refused, one of another algorithm
named), the memory of the rollout or replay buffer the hyperparameters size (at most half of the
machine's), the device (``cuda`` without CUDA is refused), the logdir (a run in it, writability).
``--timesteps`` is honest: a learner trains in whole rollouts or iterations, so the count is
rounded up to them and the header says so; more than ``baselines.options.MAX_TIMESTEPS`` are
refused. A number of timesteps may be written ``3e6``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from baselines import learners, options, rundir
from baselines.checks import choice
from baselines.training import train
from uav_pursuit_env.checks import positive_int
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, PRESETS, make_scenario
from uav_pursuit_env.sim.observations import ObsMode

#: Options a bare ``--resume`` takes (the run's own arguments come from its manifest).
RESUME_OPTIONS = ("logdir", "resume", "no_progress_bar")


def common_parser(add_help: bool = False) -> argparse.ArgumentParser:
    """The options every learner takes (a learner's own are added from its options dataclass)."""
    p = argparse.ArgumentParser(prog="python train.py", description=__doc__.split("\n\n")[0], add_help=add_help,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter, allow_abbrev=False)
    defaults: dict[str, list[str]] = {}
    for algo in learners.algorithms():
        defaults.setdefault(learners.default_backend(algo), []).append(algo)
    implied = "; ".join(f"{backend} for {', '.join(algos)}" for backend, algos in defaults.items())
    p.add_argument("--backend", default=None, help=f"one of {learners.backends()} (default: {implied})")
    p.add_argument("--algo", default="ppo", help=f"one of {learners.algorithms()}")
    p.add_argument("--scenario", default=None, help=f"scenario preset, one of {sorted(PRESETS)} (default: "
                                                    f"{DEFAULT_SCENARIO}; pursuit_evasion for --team target)")
    p.add_argument("--timesteps", type=options.count, default=None,
                   help=f"agent timesteps to train, rounded up to whole rollouts (default: the learner's; "
                        f"at most {options.MAX_TIMESTEPS:.0e})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--obs-mode", default=ObsMode.ESTIMATE.value, help=f"one of {[m.value for m in ObsMode]}")
    p.add_argument("--max-steps", type=int, default=None, help="episode length (Scenario.max_steps; default: the scenario's)")
    p.add_argument("--message-dim", type=int, default=None,
                   help="message channels in each chaser's action (Scenario.message_dim; default: the scenario's)")
    p.add_argument("--n-chasers", type=int, default=None, help="team size (make_scenario's n_chasers; default: the scenario's)")
    p.add_argument("--logdir", type=Path, default=None, help="default: runs/<algo>[-residual]-<scenario>-<obs>-s<seed>")
    p.add_argument("--overwrite", action="store_true", help="replace the run in --logdir (its outputs are removed first)")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N, mps, auto")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--resume", nargs="?", const=True, default=None, type=Path, metavar="MODEL",
                   help="alone: continue the run in --logdir (interrupted or crashed) to its timesteps; "
                        "with a model saved by this script: start a new run from it")
    p.add_argument("--hp", action="append", default=[], metavar="KEY=JSON",
                   help="override a hyperparameter, e.g. --hp n_steps=1024 --hp 'policy_kwargs={\"net_arch\":[64,64]}'")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes of the final evaluation (held-out seeds)")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--self-play", type=int, default=None, metavar="ROUNDS",
                   help="alternate ROUNDS rounds of the pursuit-evasion game: the evader against the latest chasers "
                        "(the scripted ones first), then the chasers against that evader, each a run of its own in "
                        "LOGDIR/round<k>-<team> (default LOGDIR: runs/selfplay-s<seed>); a completed one is reused")
    return p


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: the common options and those of every installed learner."""
    p = common_parser(add_help=True)
    declared = set(vars(p.parse_args([])))
    for learner in learners.available():
        options.add_options(p, learner.options, skip=declared)
        declared |= learner.option_names
    return p


def learner_options(args: argparse.Namespace, rest: Sequence[str], argv: Sequence[str], learner: learners.Learner) -> Any:
    """``learner``'s options from what the common parser left (``rest``) and the common options its
    fields share (``--resume``); an option only other learners take is refused, naming them."""
    own = argparse.ArgumentParser(prog="python train.py", add_help=False, allow_abbrev=False)
    options.add_options(own, learner.options, skip=vars(args))
    mine, unknown = own.parse_known_args(rest)
    if unknown:
        every = build_parser().parse_args(argv)  # argparse's own error for an option no learner takes
        declared = {name for other in learners.available() for name in other.option_names}
        given = [name for name in declared if getattr(every, name, None) is not None]
        learners.refuse_options(learner, sorted(given, key=lambda name: _position(argv, options.flag_of(name))))
        raise ValueError(f"unrecognized arguments: {' '.join(unknown)}")
    return learner.options(**options.given(args, learner.options), **options.given(mine, learner.options))


def _position(argv: Sequence[str], flag: str) -> int:
    """Where ``flag`` first appears in ``argv`` (as ``--flag`` or ``--flag=value``)."""
    return next((i for i, token in enumerate(argv) if token == flag or token.startswith(flag + "=")), len(argv))


def _parse_hp(items: Sequence[str]) -> dict[str, Any]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--hp expects KEY=JSON_VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value  # a bare string, e.g. --hp ent_coef=auto
    return out


def _env_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The Scenario overrides the options ask for (checked by ``make_scenario``)."""
    if args.max_steps is not None:
        positive_int("--max-steps", args.max_steps)
    given = {"max_steps": args.max_steps, "message_dim": args.message_dim, "n_chasers": args.n_chasers}
    overrides: dict[str, Any] = {"obs_mode": args.obs_mode, **{k: v for k, v in given.items() if v is not None}}
    make_scenario(args.scenario, **overrides)
    return overrides


def resolve(args: argparse.Namespace, rest: Sequence[str], argv: Sequence[str],
            continuing: rundir.Plan | None = None) -> tuple[learners.Learner, learners.Prepared]:
    """Check every argument (``args``: the common options, ``rest`` the learner's) and prepare the
    run; nothing is created or written. ``continuing`` is the plan of a run a bare ``--resume``
    continues (:func:`resume_args`)."""
    learner = learners.find(args.algo, args.backend)
    if args.resume is not None and learner.not_resumable:
        raise ValueError(f"--resume: {learners.resume_refused(learner)}")
    opts = learner_options(args, rest, argv, learner)
    args.scenario = args.scenario or getattr(opts, "default_scenario", DEFAULT_SCENARIO)
    choice("--scenario", args.scenario, PRESETS)
    choice("--obs-mode", args.obs_mode, [m.value for m in ObsMode])
    positive_int("--eval-episodes", args.eval_episodes)
    request = learners.Request(args.algo, args.scenario, _env_overrides(args),
                               None if args.timesteps is None else options.timesteps("--timesteps", args.timesteps),
                               args.seed, args.device, positive_int("--threads", args.threads), _parse_hp(args.hp),
                               args.logdir, args.overwrite, continuing)
    if getattr(opts, "resume", None) is not None:
        learners.resume_source(learner, args.algo, opts.resume)
    return learner, learner.prepare(request, opts)


def resume_args(args: argparse.Namespace, rest: Sequence[str],
                parser: argparse.ArgumentParser) -> tuple[argparse.Namespace, list[str], rundir.Plan]:
    """For a bare ``--resume``: the arguments the run in ``--logdir`` was started with (common and
    its learner's), resuming from the model its learner continues from, and the plan that reopens it."""
    given = [f"--{k.replace('_', '-')}" for k, v in vars(args).items()
             if k not in RESUME_OPTIONS and v != parser.get_default(k)] + [t for t in rest if t.startswith("-")]
    if given:
        raise ValueError(f"--resume continues a run with the arguments it was started with; it takes only --logdir "
                         f"and --no-progress-bar, got {', '.join(given)}")
    logdir = args.logdir or Path("runs") / f"{args.algo}-{args.scenario or DEFAULT_SCENARIO}-{args.obs_mode}-s{args.seed}"
    manifest, learner = rundir.read_manifest(logdir), None
    if manifest is not None:
        old = parser.parse_known_args(manifest["argv"])[0]
        learner = learners.find(old.algo, old.backend)
        if learner.continue_from is None:
            raise ValueError(learners.continuation_refused(learner, logdir))
    plan = rundir.plan(logdir, resume=True, final_model=learner.final_model if learner else None)
    old, old_rest = parser.parse_known_args(plan.manifest["argv"])
    old.resume, old.logdir, old.overwrite, old.no_progress_bar = learner.continue_from(plan), plan.logdir, False, \
        args.no_progress_bar
    return old, old_rest, plan


def prepare(argv: Sequence[str]) -> tuple[learners.Learner, learners.Prepared, list[str], int]:
    """Check every argument and prepare the run (nothing is created or written): the learner, the
    prepared run, the command line its manifest records (a resumed run's own) and the episodes of
    its final evaluation."""
    parser = common_parser()
    args, rest = parser.parse_known_args(argv)
    continuing = None
    if args.resume is True:
        args, rest, continuing = resume_args(args, rest, parser)
        argv = continuing.manifest["argv"]
    return (*resolve(args, rest, argv, continuing), list(argv), args.eval_episodes)


def _without(argv: Sequence[str], valued: Sequence[str], flags: Sequence[str] = ()) -> list[str]:
    """``argv`` without the options in ``valued`` (with their values) and the ``flags``."""
    kept, skip = [], False
    for token in argv:
        if skip or token.split("=")[0] in valued:
            skip = not skip and "=" not in token
        elif token not in flags:
            kept.append(token)
    return kept


def self_play(argv: Sequence[str], parser: argparse.ArgumentParser) -> dict[str, Any]:
    """``--self-play ROUNDS``: the rounds' runs, alternately the target's and the chasers', each
    against the other team's latest model; the rest of ``argv`` applies to every run (``--residual``
    to the chasers' only)."""
    args, _ = parser.parse_known_args(argv)
    for name in ("team", "opponent", "resume"):
        if any(token == f"--{name}" or token.startswith(f"--{name}=") for token in argv):
            parser.error(f"--self-play sets --team and --opponent of each run itself; --{name} cannot be given")
    if args.scenario not in (None, "pursuit_evasion") or args.self_play < 1:
        parser.error("--self-play needs a positive number of rounds, on the pursuit_evasion scenario")
    logdir = args.logdir or Path("runs") / f"selfplay-s{args.seed}"
    rest = {"chasers": _without(argv, ("--self-play", "--logdir"))}
    rest["target"] = _without(rest["chasers"], ("--residual-scale",), ("--residual",))
    latest, runs = {"chasers": "scripted"}, {}
    for k in range(1, args.self_play + 1):
        for team, other in (("target", "chasers"), ("chasers", "target")):
            run = logdir / f"round{k}-{team}"
            manifest = rundir.read_manifest(run)
            if manifest is not None and manifest["status"] == "completed":
                print(f"[self-play] {run}: completed, reused", flush=True)
            else:
                main([*rest[team], "--scenario", "pursuit_evasion", "--team", team, "--opponent", latest[other],
                      "--logdir", str(run)])
            latest[team] = runs[run.name] = str(run / "final_model.zip")
    return {"runs": runs}


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Check everything, build the env and the model, then open the logdir and train (see the
    module docstring); bad input exits with status 2 before anything is written."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "-h" in argv or "--help" in argv:
        build_parser().parse_args(argv)
    parser = common_parser()
    if parser.parse_known_args(argv)[0].self_play is not None:
        return self_play(argv, parser)
    try:
        learner, prepared, recorded, eval_episodes = prepare(argv)
    except (ValueError, TypeError, FileNotFoundError, ImportError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        print("[train] interrupted before training started; nothing was written", file=sys.stderr)
        raise SystemExit(rundir.INTERRUPTED_EXIT) from None
    try:
        return train(learner, prepared, recorded, eval_episodes, progress_bar="--no-progress-bar" not in argv)
    except rundir.Refused as exc:  # another run holds the logdir, or wrote into it since it was checked
        parser.error(str(exc))


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    main(sys.argv[1:])
