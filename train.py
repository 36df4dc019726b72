"""Train a parameter-shared baseline (Stable-Baselines3, TorchRL or RLlib) on the pursuit env and evaluate it.

``python train.py`` trains PPO on the default ``cooperative`` scenario in ``estimate`` observation
mode and evaluates it against the random and the scripted policy on held-out seeds (about 7 minutes
on 2 CPU cores; residual PPO about 9, SAC's default budget about 20-24). Examples::

    python train.py                                   # PPO
    python train.py --residual                        # PPO correcting the scripted controller
    python train.py --algo sac --timesteps 400000     # SAC
    python train.py --algo mappo                      # MAPPO on TorchRL: centralised critic on env.state()
    python train.py --algo ippo                       # IPPO on TorchRL: per-agent critics
    python train.py --vec supersuit --timesteps 20000 # the SuperSuit parameter-sharing path
    python train.py --backend rllib                   # RLlib PPO, env runners on a local Ray instance
    python train.py --backend rllib --address auto    # ... on the cluster of `ray start --head`

Why ``estimate`` by default: the policy then sees the env-run EKFs' estimates, the same
information the scripted controller acts on in that mode, so the comparison is like for like and
the learner does the control, not the filtering. In ``truth`` mode the scripted controller tracks
to centimetres (noise-free); in ``measurement`` mode a feed-forward network would have to filter
raw GPS and seeker readings itself.

What makes PPO track (see :mod:`baselines.sb3`): the network sees :func:`egocentric features
<baselines.sb3.egocentric_features>` of its observation (relative vectors in its heading frame,
implied slot errors in metres and signed-log metres); training adds potential-based shaping
``Phi = -log(1 + d)`` of the true distance to slot (``--shaping log``; it leaves the optimal
policies unchanged and spends the learning signal where precision is won; every reported return is
the env's own); exploration is wide on the speed command and narrow on the others.

A run writes to ``--logdir``: TensorBoard logs (``tb/``), periodic checkpoints (``checkpoints/``),
the validation curve of the eval callback (``evaluations.json``, ``learning_curve.png``), the best
validated model (``best_model.zip``), the final model with the config that made it
(``final_model.zip``, see :mod:`baselines.sb3`), the final evaluation (``results.json``,
``results.md``) and the manifest ``run.json`` (command line, config, package versions, seed,
status, start and end times, timesteps; :mod:`baselines.rundir`). Every file is written
atomically (a temporary file, then a rename).

Run directories never lose data. A ``--logdir`` that exists and is not empty is refused, unless
``--resume`` (alone: continue the run it holds, from its final model if it was interrupted, else
from its latest checkpoint, to the timesteps it was started with, with the arguments it was
started with) or ``--overwrite`` (remove that run's outputs first; a directory holding anything
train.py did not write is refused). The first line printed says which: a new run, a replaced one,
or a resumed one. ``--resume MODEL.zip`` starts a new run from a saved model instead.

Ctrl-C stops training at the next step: the final model (``final_model.zip``) and the evaluation
curve so far are saved, the manifest says ``interrupted`` and the command that resumes the run is
printed (exit status 130); a second Ctrl-C exits at once (manifest ``aborted``).

Every argument is checked before any work -- before the logdir is created and before the first
episode: algorithm, scenario, hyperparameters (``--hp``: against the algorithm's signature and
ranges), a ``--resume`` model (loaded whole: a damaged file is refused), the device (``cuda``
without CUDA is refused), the logdir (a run in it, writability). ``--timesteps`` is honest: SB3
trains in whole rollouts (PPO: ``n_steps`` per sub-env), so the count is rounded up to whole
rollouts and the header says so; checkpoint and validation frequencies are whole rollouts too (at
most one each per rollout), and more than ``MAX_TIMESTEPS`` are refused. A number of timesteps may
be written ``3e6``.

``--algo mappo`` and ``--algo ippo`` (the ``torchrl`` extra; ``--backend torchrl``, implied) train
:mod:`baselines.torchrl_mappo` on the batched TorchRL env: one actor shared by the chasers on the
same egocentric features and log shaping (TorchRL's ``--hp``: :func:`baselines.torchrl_mappo.default_hyperparameters`,
e.g. ``--hp shaping=none``), with a centralised critic on the env's global state (MAPPO) or
per-agent critics (IPPO); 2.5M agent timesteps by default (11 minutes on 2 cores). The run
directory is the same -- ``run.json``, ``tb/``, ``checkpoints/``, ``evaluations.json``,
``learning_curve.png``, ``best_model.pt``, ``final_model.pt`` (networks, normalisation statistics,
optimiser state and config; ``python -m baselines.evaluate --policy RUN/final_model.pt`` tables it),
``results.json`` / ``results.md`` -- and so are the checks before any work (hyperparameters through
:func:`baselines.torchrl_mappo.check_hyperparameters`, a ``--resume`` checkpoint of another
algorithm or kind refused naming both) and Ctrl-C, which stops after the current iteration (a few
seconds), saves ``final_model.pt`` and prints the command that trains on from it. Two differences:
such a run does not continue in place (a bare ``--resume`` is refused); ``--resume MODEL.pt``
starts a new run from the model's networks, normalisers and optimiser (the learning-rate schedule
and the reward scale start afresh). ``--timesteps`` is rounded up to whole iterations (``n_envs x
rollout_steps x chasers`` agent timesteps); validations and checkpoints fall at 1/10 and 1/4 of the
run (``--eval-freq``/``--checkpoint-freq`` are refused), and the SB3-only options (``--vec``,
``--features``, ``--shaping``, ``--residual``) are refused.

``--backend rllib`` (the ``ray`` extra) trains one PPO module shared by all chasers with RLlib on
the PettingZoo env (:mod:`baselines.rllib`), with ``--num-env-runners`` sampling actors spread
over the Ray cluster (``--address``; a local instance otherwise); it checkpoints into
``<logdir>/checkpoint`` and ends with the same evaluation table as the SB3 path.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines import rundir
from uav_pursuit_env.scenarios import OBS_MODES
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, PRESETS, make_scenario

DEFAULT_OBS_MODE = "estimate"
#: Agent timesteps per algorithm (each chaser's step counts once). Measured on 2 idle cores: PPO
#: 6.7 min (the default job, within 15 min), SAC 19-24 min (its updates dominate; README table).
DEFAULT_TIMESTEPS = {"ppo": 3_000_000, "sac": 400_000}
DEFAULT_N_ENVS = {"ppo": 16, "sac": 8}
#: The most agent timesteps a run may ask for: about two weeks at the ~10k agent timesteps/s of
#: PPO on two cores; more cannot finish, and its validations and checkpoints would never come.
MAX_TIMESTEPS = 10**10
BACKENDS = ("sb3", "rllib", "torchrl")
#: The algorithms of ``--backend torchrl`` (:mod:`baselines.torchrl_mappo`), its default for them.
TORCHRL_ALGOS = ("mappo", "ippo")
#: Agent timesteps of ``--backend rllib`` (PPO sampling the ParallelEnv, one episode per env runner).
RLLIB_DEFAULT_TIMESTEPS = 150_000
#: Options that only the SB3 backend has (argparse dest names; their parser default is None).
SB3_ONLY = ("vec", "features", "shaping", "shaping_scale", "resume", "eval_freq", "n_envs")
#: Of those, what ``--backend torchrl`` has not: its shaping is a hyperparameter (``--hp shaping=none``),
#: its validations and checkpoints fall at 1/10 and 1/4 of the run.
NOT_TORCHRL = ("vec", "features", "shaping", "shaping_scale", "eval_freq", "checkpoint_freq")
#: Options a bare ``--resume`` takes (the run's own arguments come from its manifest).
RESUME_OPTIONS = ("logdir", "resume", "no_progress_bar")
EVALUATIONS = 10  # validation points on the learning curve
CHECKPOINTS = 4
DEVICE_TYPES = ("cpu", "cuda", "mps")


def count(text: str) -> int:
    """An argparse type: a whole number, also written ``3e6``."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number (e.g. 3000000 or 3e6), got {text!r}") from None
    if not (math.isfinite(value) and value == int(value)):
        raise argparse.ArgumentTypeError(f"expected a whole number (e.g. 3000000 or 3e6), got {text!r}")
    return int(value)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python train.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--backend", default=None,
                   help=f"one of {list(BACKENDS)}: Stable-Baselines3 here, RLlib on Ray, or TorchRL "
                        f"(default: torchrl for {' and '.join(TORCHRL_ALGOS)}, else sb3)")
    p.add_argument("--algo", default="ppo",
                   help="ppo or sac (SB3), mappo (centralised critic on the global state) or ippo (TorchRL); "
                        "rllib: ppo")
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, help=f"scenario preset, one of {sorted(PRESETS)}")
    p.add_argument("--timesteps", type=count, default=None,
                   help=f"agent timesteps to train, rounded up to whole rollouts (default per algo: {DEFAULT_TIMESTEPS}; "
                        f"mappo, ippo: baselines.torchrl_mappo.DEFAULT_TIMESTEPS; rllib: {RLLIB_DEFAULT_TIMESTEPS}; "
                        f"at most {MAX_TIMESTEPS:.0e})")
    p.add_argument("--n-envs", type=int, default=None,
                   help=f"episodes stepped together; sub-envs = n_envs x chasers (default {DEFAULT_N_ENVS}; "
                        f"mappo, ippo: baselines.torchrl_mappo.DEFAULT_N_ENVS)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--obs-mode", default=DEFAULT_OBS_MODE, help=f"one of {list(OBS_MODES)}")
    p.add_argument("--residual", action="store_true",
                   help="residual RL: the action corrects the scripted policy's command (uav_pursuit_env.envs.wrappers)")
    p.add_argument("--residual-scale", type=float, default=None,
                   help="scale of the residual correction (default: uav_pursuit_env.envs.wrappers.RESIDUAL_SCALE)")
    p.add_argument("--max-steps", type=int, default=None, help="episode length (Scenario.max_steps; default: the scenario's)")
    p.add_argument("--message-dim", type=int, default=None,
                   help="message channels in each chaser's action (Scenario.message_dim; default: the scenario's)")
    p.add_argument("--logdir", type=Path, default=None, help="default: runs/<algo>[-residual]-<scenario>-<obs>-s<seed>")
    p.add_argument("--overwrite", action="store_true", help="replace the run in --logdir (its outputs are removed first)")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N, mps, auto")
    p.add_argument("--vec", default=None,
                   help="native (PursuitVecEnv) or supersuit (ParallelEnv via SuperSuit) (default: native)")
    p.add_argument("--features", default=None,
                   help="network input: egocentric (heading-frame relative vectors and slot errors) or raw "
                        "(default: egocentric)")
    p.add_argument("--shaping", default=None,
                   help="training-only potential-based reward shaping: log or none (default: log with --vec native, "
                        "none with supersuit, which cannot see the true distances)")
    p.add_argument("--shaping-scale", type=float, default=None, help="scale of the shaping potential (default: 1)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--resume", nargs="?", const=True, default=None, type=Path, metavar="MODEL.zip",
                   help="alone: continue the run in --logdir (interrupted or crashed) to its timesteps; "
                        "with a model saved by this script: start a new run from it")
    p.add_argument("--hp", action="append", default=[], metavar="KEY=JSON",
                   help="override a hyperparameter, e.g. --hp n_steps=1024 --hp 'policy_kwargs={\"net_arch\":[64,64]}'")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes of the final evaluation (held-out seeds)")
    p.add_argument("--val-episodes", type=int, default=8, help="episodes per validation of the eval callback")
    p.add_argument("--eval-freq", type=count, default=None,
                   help=f"timesteps between validations, whole rollouts (default: 1/{EVALUATIONS} of the run)")
    p.add_argument("--checkpoint-freq", type=count, default=None,
                   help=f"timesteps between checkpoints, whole rollouts (default: 1/{CHECKPOINTS})")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--address", default=None,
                   help="rllib: join this Ray cluster ('auto' after `ray start --head`, or ray://host:10001); "
                        "default: start a local instance")
    p.add_argument("--num-env-runners", type=int, default=2, help="rllib: sampling actors (Ray workers)")
    return p


def _positive(value: Any, name: str) -> int:
    if value is None or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _timesteps(value: Any, name: str) -> int:
    """A positive number of agent timesteps, at most :data:`MAX_TIMESTEPS`."""
    value = _positive(value, name)
    if value > MAX_TIMESTEPS:
        raise ValueError(f"{name} must be at most {MAX_TIMESTEPS:,} agent timesteps (more cannot finish), got {value:.3g}")
    return value


def _whole_rollouts(value: int, rollout: int) -> int:
    """``value`` rounded up to whole rollouts (at least one)."""
    return max(1, -(-value // rollout)) * rollout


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


def _residual_scale(args: argparse.Namespace) -> float | None:
    """The residual policy's correction scale, or None for a plain policy."""
    from uav_pursuit_env.envs.wrappers import RESIDUAL_SCALE

    if not args.residual:
        if args.residual_scale is not None:
            raise ValueError("--residual-scale needs --residual")
        return None
    scale = RESIDUAL_SCALE if args.residual_scale is None else args.residual_scale
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"--residual-scale must be a finite positive number, got {scale!r}")
    return float(scale)


def _env_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The Scenario overrides the options ask for (checked by ``make_scenario``)."""
    overrides: dict[str, Any] = {"obs_mode": args.obs_mode}
    if args.max_steps is not None:
        overrides["max_steps"] = _positive(args.max_steps, "--max-steps")
    if args.message_dim is not None:
        overrides["message_dim"] = args.message_dim
    make_scenario(args.scenario, **overrides)
    return overrides


def _device(text: str) -> str:
    """``--device`` as torch names it; a device this machine does not have is refused."""
    import torch

    if text == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    try:
        device = torch.device(text)
    except RuntimeError as exc:
        raise ValueError(f"--device {text!r} is not a torch device: {exc}") from None
    if device.type not in DEVICE_TYPES:
        raise ValueError(f"--device must be one of cpu, cuda, cuda:N, mps or auto, got {text!r}")
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"--device {text!r}: CUDA is not available on this machine (torch {torch.__version__} "
                             f"{'has no CUDA build' if torch.version.cuda is None else 'finds no GPU'}); use --device cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"--device {text!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"--device {text!r}: MPS is not available on this machine; use --device cpu")
    return str(device)


def _logdir(args: argparse.Namespace, name: str) -> Path:
    return args.logdir if args.logdir is not None else Path("runs") / name


def resolve(args: argparse.Namespace, continuing: rundir.Plan | None = None) -> dict[str, Any]:
    """Check every argument and return the run's settings; ``ValueError`` on bad input. Nothing is
    created, written or trained. ``continuing`` is the plan of a run being resumed (:func:`resume_args`)."""
    from baselines import sb3

    sb3.check_choice(args.algo, [*sb3.ALGORITHMS, *TORCHRL_ALGOS], "--algo")
    args.backend = args.backend or ("torchrl" if args.algo in TORCHRL_ALGOS else "sb3")
    sb3.check_choice(args.backend, BACKENDS, "--backend")
    sb3.check_choice(args.scenario, PRESETS, "--scenario")
    sb3.check_choice(args.obs_mode, OBS_MODES, "--obs-mode")
    _positive(args.eval_episodes, "--eval-episodes")
    overrides = _env_overrides(args)
    residual_scale = _residual_scale(args)
    if args.backend == "rllib":
        return _resolve_rllib(args, overrides, residual_scale)
    if args.address is not None:
        raise ValueError("--address needs --backend rllib")
    if (args.backend == "torchrl") != (args.algo in TORCHRL_ALGOS):
        raise ValueError(f"--backend {args.backend} does not train --algo {args.algo}: mappo and ippo train on "
                         f"TorchRL (--backend torchrl), ppo and sac on Stable-Baselines3 (--backend sb3)")
    if args.backend == "torchrl":
        return _resolve_torchrl(args, overrides, residual_scale, continuing)
    args.vec = args.vec or "native"
    args.features = args.features or "egocentric"
    args.shaping_scale = 1.0 if args.shaping_scale is None else args.shaping_scale
    sb3.check_choice(args.vec, sb3.VEC_BACKENDS, "--vec")
    sb3.check_choice(args.features, sb3.FEATURES, "--features")
    shaping = args.shaping or ("log" if args.vec == "native" else "none")
    sb3.check_choice(shaping, sb3.SHAPINGS, "--shaping")
    if shaping != "none" and args.vec != "native":
        raise ValueError(f"--shaping {shaping} needs --vec native (it reads the true distances from the batched world); "
                         "use --shaping none with --vec supersuit")
    if not (np.isfinite(args.shaping_scale) and args.shaping_scale > 0):
        raise ValueError(f"--shaping-scale must be a positive number, got {args.shaping_scale!r}")
    requested = _timesteps(DEFAULT_TIMESTEPS[args.algo] if args.timesteps is None else args.timesteps, "--timesteps")
    n_envs = _positive(DEFAULT_N_ENVS[args.algo] if args.n_envs is None else args.n_envs, "--n-envs")
    _positive(args.threads, "--threads")
    _positive(args.val_episodes, "--val-episodes")
    device = _device(args.device)
    scenario = make_scenario(args.scenario, **overrides)
    sub_envs = n_envs * scenario.n_chasers
    hyper = sb3.default_hyperparameters(args.algo, args.residual)
    hyper.update(_parse_hp(args.hp))
    hyper = sb3.check_hyperparameters(args.algo, hyper, sub_envs)
    start = _check_resume_model(args, scenario, residual_scale) if args.resume is not None else 0
    rollout = sb3.rollout_timesteps(args.algo, hyper, sub_envs)
    schedule = _schedule(args, hyper, requested, rollout, start, continuing)
    name = f"{args.algo}{'-residual' if args.residual else ''}-{args.scenario}-{args.obs_mode}-s{args.seed}"
    logdir = _logdir(args, name)
    plan = continuing or rundir.plan(logdir, overwrite=args.overwrite)
    train = {"timesteps": schedule["timesteps"], "requested_timesteps": requested, "n_envs": n_envs, "seed": args.seed,
             "vec": args.vec, "device": device, "threads": args.threads, "shaping": shaping,
             "shaping_scale": args.shaping_scale, "resume": None if args.resume is None else str(args.resume),
             "eval_freq": schedule["eval_freq"], "checkpoint_freq": schedule["checkpoint_freq"],
             "val_episodes": args.val_episodes}
    config = sb3.PolicyConfig.create(args.algo, args.scenario, overrides, hyper, train, args.features, residual_scale)
    label = f"{args.algo.upper()}{' residual' if args.residual else ''}"
    target = start + schedule["timesteps"]
    return {"backend": "sb3", "config": config, "logdir": logdir, "label": label, "name": name, "plan": plan,
            "notes": schedule["notes"], "start": start, "target": target, "requested": requested}


def _check_resume_model(args: argparse.Namespace, scenario: Any, residual_scale: float | None) -> int:
    """Check the ``--resume`` model against the run's arguments and load it whole (a damaged file
    is refused here, before the logdir exists); returns the agent timesteps it was trained for."""
    from baselines import sb3

    source = f"--resume {str(args.resume)!r}"
    saved = _resume_config(args)
    sb3.check_layout(saved, scenario, source)
    if saved.features != args.features:
        raise ValueError(f"{source} takes {saved.features!r} features, but --features is {args.features!r}")
    if saved.residual_scale != residual_scale:
        trained = "no residual" if saved.residual_scale is None else f"residual scale {saved.residual_scale}"
        raise ValueError(f"{source} was trained with {trained}; pass the same --residual/--residual-scale")
    model, _ = sb3.load_model(args.resume, device="cpu")
    return int(model.num_timesteps)


def _schedule(args: argparse.Namespace, hyper: dict[str, Any], requested: int, rollout: int, start: int,
              continuing: rundir.Plan | None) -> dict[str, Any]:
    """Timesteps to train in this session and the checkpoint and validation frequencies, in whole
    rollouts of ``rollout`` agent timesteps (what SB3 trains in); ``notes`` say what was rounded."""
    unit = f"{args.algo.upper()} trains in whole rollouts of {rollout:,} agent timesteps"
    total = _whole_rollouts(requested, rollout)
    notes = [] if total == requested else [f"--timesteps {requested:,} -> {total:,}: {unit}"]
    if args.algo == "sac" and start == 0 and total <= hyper.get("learning_starts", 100):
        raise ValueError(f"--timesteps {requested:,} is not more than SAC's learning_starts "
                         f"({hyper.get('learning_starts', 100):,}): no gradient step would be taken; "
                         f"pass more --timesteps or a smaller --hp learning_starts")
    freqs = {}
    for key, flag, parts in (("eval_freq", "--eval-freq", EVALUATIONS), ("checkpoint_freq", "--checkpoint-freq", CHECKPOINTS)):
        given = getattr(args, key)
        freq = _timesteps(given, flag) if given is not None else -(-total // parts)
        freqs[key] = _whole_rollouts(freq, rollout)
        if given is not None and freqs[key] != given:
            notes.append(f"{flag} {given:,} -> {freqs[key]:,}: {unit}")
    if continuing is not None:  # the rest of the run being resumed
        total = max(0, continuing.manifest["timesteps"]["target"] - start)
        notes = []
    return {"timesteps": total, "notes": notes, **freqs}


def resume_args(args: argparse.Namespace, parser: argparse.ArgumentParser) -> tuple[argparse.Namespace, rundir.Plan]:
    """For a bare ``--resume``: the arguments the run in ``--logdir`` was started with, resuming
    from its final model (interrupted) or its latest checkpoint, and the plan that reopens it."""
    given = [f"--{k.replace('_', '-')}" for k, v in vars(args).items()
             if k not in RESUME_OPTIONS and v != parser.get_default(k)]
    if given:
        raise ValueError(f"--resume continues a run with the arguments it was started with; it takes only --logdir "
                         f"and --no-progress-bar, got {', '.join(given)}")
    name = f"{args.algo}-{args.scenario}-{args.obs_mode}-s{args.seed}"
    plan = rundir.plan(_logdir(args, name), resume=True)
    old = parser.parse_args(plan.manifest["argv"])
    model = plan.logdir / "final_model.zip"
    if plan.manifest["status"] != "interrupted" or not model.is_file():
        checkpoints = sorted((plan.logdir / "checkpoints").glob("model_*_steps.zip"),
                             key=lambda p: int(p.stem.split("_")[1]))
        if not checkpoints:
            raise ValueError(f"--resume: the run in {str(plan.logdir)!r} ({plan.manifest['status']}) has no saved "
                             f"model to continue from (no final_model.zip, no checkpoints)")
        model = checkpoints[-1]
    old.resume, old.logdir, old.overwrite, old.no_progress_bar = model, plan.logdir, False, args.no_progress_bar
    return old, plan


def _resolve_rllib(args: argparse.Namespace, overrides: dict[str, Any], residual_scale: float | None) -> dict[str, Any]:
    """Settings of ``--backend rllib`` (see :func:`resolve`)."""
    import inspect

    from baselines import rllib

    if args.algo != "ppo":
        raise ValueError(f"--backend rllib trains PPO only, got --algo {args.algo!r}")
    _refuse_options(args, SB3_ONLY, "only apply to --backend sb3")
    if args.device != "cpu":
        raise ValueError(f"--backend rllib trains on the CPU here, got --device {args.device!r}")
    ppo = _parse_hp(args.hp)
    allowed = [p for p in inspect.signature(rllib.build_config).parameters if p not in ("env_config", "num_env_runners", "seed")]
    unknown = sorted(set(ppo) - set(allowed))
    if unknown:
        raise ValueError(f"--hp {unknown} are not RLlib PPO settings here; expected some of {allowed}")
    runners = _positive(args.num_env_runners, "--num-env-runners")
    try:
        rllib.build_config({"scenario": args.scenario, "residual_scale": residual_scale, **overrides}, runners,
                           args.seed, **ppo)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--hp: {exc}") from None
    num_cpus = None if args.address is not None else os.cpu_count()
    n_chasers = make_scenario(args.scenario, **overrides).n_chasers
    # RLlib counts env steps; every chaser takes one agent step in each
    timesteps = _timesteps(RLLIB_DEFAULT_TIMESTEPS if args.timesteps is None else args.timesteps, "--timesteps")
    checkpoint_freq = _timesteps(args.checkpoint_freq or max(1, timesteps // CHECKPOINTS), "--checkpoint-freq")
    env_steps, checkpoint_freq = -(-timesteps // n_chasers), -(-checkpoint_freq // n_chasers)
    name = f"rllib-ppo{'-residual' if args.residual else ''}-{args.scenario}-{args.obs_mode}-s{args.seed}"
    logdir = _logdir(args, name)
    plan = rundir.plan(logdir, overwrite=args.overwrite)
    train = {"scenario": args.scenario, "overrides": overrides, "residual_scale": residual_scale,
             "timesteps": env_steps, "logdir": logdir,
             "seed": args.seed, "num_env_runners": runners,
             "address": args.address, "num_cpus": num_cpus, "checkpoint_freq": checkpoint_freq, **ppo}
    label = f"RLlib PPO{' residual' if args.residual else ''}"
    return {"backend": "rllib", "rllib": train, "logdir": logdir, "label": label, "name": name,
            "scenario": args.scenario, "overrides": overrides, "threads": args.threads, "plan": plan,
            "notes": [], "start": 0, "target": env_steps * n_chasers}


def _resume_config(args: argparse.Namespace) -> Any:
    """The config of the ``--resume`` model (an SB3 ``.zip`` or a TorchRL ``.pt``); a model of
    another algorithm than ``--algo`` is refused, naming both."""
    from baselines.evaluate import saved_config

    saved = saved_config(args.resume)
    if saved.algo != args.algo:
        kind = "TorchRL checkpoint (.pt)" if saved.algo in TORCHRL_ALGOS else "Stable-Baselines3 model (.zip)"
        raise ValueError(f"--resume {str(args.resume)!r} is a {kind} of {saved.algo}, but --algo is {args.algo!r}: "
                         f"a run resumes from a model of its own algorithm")
    return saved


def _refuse_options(args: argparse.Namespace, names: Sequence[str], why: str) -> None:
    """A ``ValueError`` naming the options of ``names`` (argparse dest names) that were given."""
    given = [f"--{k.replace('_', '-')}" for k in names if getattr(args, k) is not None]
    if given:
        raise ValueError(f"{', '.join(given)} {why}")


def _resolve_torchrl(args: argparse.Namespace, overrides: dict[str, Any], residual_scale: float | None,
                     continuing: rundir.Plan | None) -> dict[str, Any]:
    """Settings of ``--backend torchrl`` (MAPPO / IPPO, :mod:`baselines.torchrl_mappo`; see :func:`resolve`)."""
    from baselines import torchrl_mappo

    if continuing is not None:  # rundir refuses a bare --resume of a TorchRL run; this is the backstop
        raise ValueError("--resume: MAPPO/IPPO runs do not continue in place")
    if residual_scale is not None:
        raise ValueError(f"--residual is an SB3 option; --algo {args.algo} learns the command itself")
    _refuse_options(args, NOT_TORCHRL, f"do not apply to --algo {args.algo} (TorchRL: its reward shaping is "
                                       f"--hp shaping=..., its validations and checkpoints fall at 1/"
                                       f"{torchrl_mappo.EVALUATIONS} and 1/{torchrl_mappo.CHECKPOINTS} of the run)")
    requested = _timesteps(torchrl_mappo.DEFAULT_TIMESTEPS if args.timesteps is None else args.timesteps,
                           "--timesteps")
    n_envs = _positive(torchrl_mappo.DEFAULT_N_ENVS if args.n_envs is None else args.n_envs, "--n-envs")
    _positive(args.threads, "--threads")
    _positive(args.val_episodes, "--val-episodes")
    device = _device(args.device)
    try:
        hyper = torchrl_mappo.check_hyperparameters(args.algo, _parse_hp(args.hp))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--hp: {exc}") from None
    if args.resume is not None:
        _resume_config(args)
    config = torchrl_mappo.make_config(args.algo, args.scenario, overrides, hyper)
    rollout = torchrl_mappo.iteration_timesteps(config, n_envs)
    timesteps = _whole_rollouts(requested, rollout)
    notes = [] if timesteps == requested else \
        [f"--timesteps {requested:,} -> {timesteps:,}: {args.algo.upper()} trains in whole iterations of "
         f"{rollout:,} agent timesteps ({n_envs} episodes x {hyper['rollout_steps']} steps x "
         f"{config.layout['n_chasers']} chasers)"]
    name = f"{args.algo}-{args.scenario}-{args.obs_mode}-s{args.seed}"
    logdir = _logdir(args, name)
    plan = rundir.plan(logdir, overwrite=args.overwrite)
    run = torchrl_mappo.resolve(args.algo, args.scenario, overrides, timesteps, n_envs, args.seed, device, logdir,
                                hyper, args.val_episodes, args.resume, args.threads)
    return {"backend": "torchrl", "config": run.config, "run": run, "logdir": logdir, "label": args.algo.upper(),
            "name": name, "plan": plan, "notes": notes, "start": run.start, "target": run.start + timesteps,
            "requested": requested}


# ---------------------------------------------------------------------------------------------
# training
# ---------------------------------------------------------------------------------------------
def _callbacks(config: Any, run: rundir.RunDirectory, label: str, t0: float, stop: rundir.Interrupts) -> Any:
    """The run's SB3 callback: at every rollout boundary (the model trained on every timestep
    counted), a checkpoint every ``checkpoint_freq`` and a validation every ``eval_freq`` timesteps;
    between steps, it stops training when Ctrl-C asked for it (``boundary`` is then the last
    rollout boundary, the timesteps the model was trained on)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import unwrap_vec_normalize

    from baselines import sb3
    from baselines.evaluate import VALIDATION_SEED, evaluate

    train, logdir = config.train, run.path
    curve = logdir / "evaluations.json"

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.history: dict[str, Any] = json.loads(curve.read_text()) if curve.is_file() else \
                {"label": label, "timesteps": [], "wall_clock": []}
            self.best = max(self.history.get("return", {}).get("mean", []), default=-np.inf)
            self.boundary = self.last = 0

        def _on_training_start(self) -> None:
            self.boundary = self.last = int(self.num_timesteps)
            if not self.history["timesteps"] or self.history["timesteps"][-1] != self.boundary:
                self._validate()

        def _on_rollout_start(self) -> None:
            self._reached(int(self.num_timesteps))

        def _on_step(self) -> bool:
            return not stop.requested

        def _on_training_end(self) -> None:
            if not stop.requested:
                self._reached(int(self.num_timesteps), final=True)

        def _reached(self, timesteps: int, final: bool = False) -> None:
            self.boundary = timesteps
            if timesteps // train["checkpoint_freq"] > self.last // train["checkpoint_freq"]:
                sb3.save_policy(self.model, logdir / "checkpoints" / f"model_{timesteps}_steps.zip", config)
                run.progress(timesteps)
            if timesteps // train["eval_freq"] > self.last // train["eval_freq"] or (
                    final and self.history["timesteps"][-1] != timesteps):
                self._validate()
            self.last = timesteps

        def _validate(self) -> None:
            norm = unwrap_vec_normalize(self.training_env)
            policy = sb3.SB3Policy(self.model, config, obs_rms=norm.obs_rms if norm is not None else None)
            summary = evaluate(policy, config.scenario, train["val_episodes"], VALIDATION_SEED, **config.overrides).summary()
            self.history["timesteps"].append(self.boundary)
            self.history["wall_clock"].append(round(time.time() - t0, 1))
            for key, (mean, std) in summary.items():
                self.history.setdefault(key, {"mean": [], "std": []})
                self.history[key]["mean"].append(mean)
                self.history[key]["std"].append(std)
                self.logger.record(f"eval/{key}", mean)
            self.logger.dump(self.boundary)
            rundir.write_json(curve, self.history)
            if summary["return"][0] > self.best:
                self.best = summary["return"][0]
                sb3.save_policy(self.model, logdir / "best_model.zip", config)

    return Progress()


def prepare(settings: dict[str, Any]) -> dict[str, Any]:
    """Build the vector env and the model of an SB3 run (no file is written): anything SB3 refuses
    at construction is a ``ValueError`` here, before the logdir is created."""
    import torch

    from baselines import sb3

    config, tr = settings["config"], settings["config"].train
    torch.set_num_threads(tr["threads"])
    venv = sb3.make_vec_env(config.scenario, tr["n_envs"], tr["seed"], tr["vec"], config.features,
                            config.residual_scale, **config.overrides)
    gamma = config.hyperparameters.get("gamma", 0.99)
    if tr["shaping"] != "none":
        venv = sb3.PotentialShaping(venv, gamma, tr["shaping_scale"])
    try:
        if tr["resume"] is not None:
            venv = sb3.normalize(venv, gamma, sb3.read_config(tr["resume"]).obs_norm)
            model, _ = sb3.load_model(tr["resume"], device=tr["device"], env=venv)
        else:
            venv = sb3.normalize(venv, gamma)
            model = sb3.build_model(config.algo, venv, config.hyperparameters, tr["seed"], tr["device"], None)
    except (AssertionError, TypeError, ValueError, RuntimeError, KeyError) as exc:  # SB3 and torch on what --hp set
        venv.close()
        if tr["resume"] is not None and isinstance(exc, ValueError):
            raise
        raise ValueError(f"--hp: Stable-Baselines3 refused the hyperparameters: {type(exc).__name__}: {exc}") from None
    return {**settings, "venv": venv, "model": model}


def _open(settings: dict[str, Any], argv: Sequence[str]) -> rundir.RunDirectory:
    """Create the logdir as the plan says, write the manifest (status ``running``), print the headline."""
    import uav_pursuit_env

    plan = settings["plan"]
    if "config" in settings:
        config, versions, seed = json.loads(settings["config"].to_json()), settings["config"].versions, \
            settings["config"].train["seed"]
    else:
        config, versions, seed = settings["rllib"], {}, settings["rllib"]["seed"]
    versions = {"uav_pursuit_env": uav_pursuit_env.__version__, **versions}
    timesteps = {"requested": settings.get("requested", settings["target"]), "target": settings["target"],
                 "done": settings["start"]}
    run = rundir.RunDirectory.open(plan, argv, settings["backend"], config, seed, versions, timesteps)
    print(plan.headline(), flush=True)
    for note in settings["notes"]:
        print(f"[train] {note}", flush=True)
    return run


def train(settings: dict[str, Any], argv: Sequence[str] = (), progress_bar: bool = True) -> dict[str, Any]:
    """Run a prepared SB3 run (:func:`prepare`): open the logdir, learn, save, evaluate; returns
    the results dict. Ctrl-C ends it as the module docstring says."""
    if settings["backend"] == "rllib":
        return _train_rllib(settings, argv, progress_bar)
    if settings["backend"] == "torchrl":
        return _train_torchrl(settings, argv, progress_bar)
    run = _open(settings, argv)
    with _finishing(run):
        return _learn(settings, run, progress_bar)


@contextlib.contextmanager
def _finishing(run: rundir.RunDirectory) -> Iterator[None]:
    """Mark the run ``interrupted`` on a Ctrl-C outside training, ``failed`` on an error."""
    try:
        yield
    except KeyboardInterrupt:
        run.finish("interrupted")
        _interrupted(run)
    except SystemExit:
        raise
    except BaseException as exc:
        run.finish("failed", error=f"{type(exc).__name__}: {exc}")
        raise


def _interrupted(run: rundir.RunDirectory) -> None:
    """Say what an interrupted run kept and how to resume it, and exit with status 130."""
    t, backend = run.manifest["timesteps"], run.manifest["backend"]
    if backend == "rllib":
        print(f"[train] interrupted; RLlib runs do not resume (checkpoints: {run.path / 'checkpoints'})", flush=True)
    else:
        final = run.path / ("final_model.pt" if backend == "torchrl" else "final_model.zip")
        kept = [str(path) for path in (final, run.path / "evaluations.json") if path.is_file()]
        print(f"[train] interrupted at {t['done']:,} of {t['target']:,} agent timesteps; kept "
              f"{', '.join(kept) or 'no model yet'}. ", end="", flush=True)
        if backend == "torchrl":  # no bare --resume: a new run from the model, with the run's own arguments
            print(f"MAPPO/IPPO runs do not continue in place; train on from the model with:\n    "
                  f"{run.manifest['command']} --resume {final} --logdir NEW_DIR --timesteps {t['target'] - t['done']}",
                  flush=True)
        else:
            print(f"Resume with:\n    python train.py --logdir {run.path} --resume", flush=True)
    raise SystemExit(rundir.INTERRUPTED_EXIT)


def _stop_interrupted(run: rundir.RunDirectory) -> None:
    """After a Ctrl-C saved the final model: plot the curve so far, mark the run, exit (130)."""
    from baselines.evaluate import plot_learning_curves

    if (run.path / "evaluations.json").is_file():
        plot_learning_curves([run.path], run.path / "learning_curve.png")
    run.finish("interrupted")
    _interrupted(run)


def _learn(settings: dict[str, Any], run: rundir.RunDirectory, progress_bar: bool) -> dict[str, Any]:
    from baselines import sb3

    config, venv, model, label = settings["config"], settings["venv"], settings["model"], settings["label"]
    tr, logdir = config.train, run.path
    curve = logdir / "evaluations.json"
    previous = json.loads(curve.read_text())["wall_clock"][-1] if curve.is_file() else 0.0
    t0 = time.time() - previous
    model.tensorboard_log = str(logdir / "tb")
    print(f"[train] {label} on {config.scenario!r} ({config.overrides}), {tr['timesteps']:,} agent timesteps "
          f"from {settings['start']:,}, {venv.num_envs} sub-envs ({tr['n_envs']} episodes x "
          f"{config.layout['n_chasers']} chasers, {tr['vec']}), device {tr['device']}, logdir {logdir}", flush=True)
    with rundir.Interrupts(on_abort=lambda: run.finish("aborted")) as stop:  # until an interrupted run is saved
        progress = _callbacks(config, run, label, t0, stop)
        if tr["timesteps"] > 0:
            model.learn(tr["timesteps"], callback=progress, progress_bar=progress_bar, tb_log_name=config.algo,
                        reset_num_timesteps=tr["resume"] is None)
        if stop.requested:
            model.num_timesteps = progress.boundary  # the partial rollout was not trained on
        final = sb3.save_policy(model, logdir / "final_model.zip", config)
        run.progress(int(model.num_timesteps))
        venv.close()
        if stop.requested:
            _stop_interrupted(run)
    train_seconds = time.time() - t0
    line = (f"{int(model.num_timesteps):,} agent timesteps, {tr['n_envs']} episodes x {config.layout['n_chasers']} "
            f"chasers, seed {tr['seed']}")
    results = report(settings, str(final), config.overrides, line, train_seconds, t0,
                     {"config": json.loads(config.to_json()), "timesteps": int(model.num_timesteps)}, curves=True)
    run.finish("completed")
    return results


def _train_torchrl(settings: dict[str, Any], argv: Sequence[str], progress_bar: bool) -> dict[str, Any]:
    """``--backend torchrl`` (MAPPO / IPPO): :func:`baselines.torchrl_mappo.train_run`, then the same
    final evaluation; Ctrl-C stops after the current iteration (the final model is saved)."""
    from baselines import torchrl_mappo

    tr = settings["run"]
    config = tr.config
    run = _open(settings, argv)
    with _finishing(run):
        t0 = time.time()
        print(f"[train] {settings['label']} on {config.scenario!r} ({config.overrides}), {tr.timesteps:,} agent "
              f"timesteps from {tr.start:,}, {tr.n_envs} episodes x {config.layout['n_chasers']} chasers (TorchRL), "
              f"device {tr.device}, logdir {run.path}", flush=True)
        with rundir.Interrupts(on_abort=lambda: run.finish("aborted")) as stop:  # until an interrupted run is saved
            summary = torchrl_mappo.train_run(tr, progress_bar, stop=lambda: stop.requested,
                                              on_checkpoint=run.progress)
            run.progress(summary["timesteps"])
            if summary["interrupted"]:
                _stop_interrupted(run)
        line = (f"{summary['timesteps']:,} agent timesteps, {tr.n_envs} episodes x {config.layout['n_chasers']} "
                f"chasers, seed {tr.seed}")
        results = report(settings, summary["checkpoint"], config.overrides, line, summary["train_seconds"], t0,
                         {"config": summary["config"], "timesteps": summary["timesteps"]}, curves=True)
        run.finish("completed")
        return results


def _train_rllib(settings: dict[str, Any], argv: Sequence[str], progress_bar: bool) -> dict[str, Any]:
    """``--backend rllib``: :func:`baselines.rllib.train_rllib`, then the same final evaluation."""
    import torch

    from baselines import rllib

    torch.set_num_threads(settings["threads"])
    tr = settings["rllib"]
    run = _open(settings, argv)
    with _finishing(run):
        t0 = time.time()
        print(f"[train] {settings['label']} on {tr['scenario']!r} ({tr['overrides']}), {tr['timesteps']:,} env steps, "
              f"{tr['num_env_runners']} env runners ({'Ray at ' + tr['address'] if tr['address'] else 'local Ray'}), "
              f"logdir {settings['logdir']}", flush=True)
        summary = rllib.train_rllib(progress=progress_bar, **tr)
        train_seconds = time.time() - t0
        steps = summary["history"][-1]["env_steps"]
        n = make_scenario(tr["scenario"], **tr["overrides"]).n_chasers
        run.progress(steps * n)
        line = f"{steps:,} env steps ({steps * n:,} agent timesteps), {tr['num_env_runners']} env runners, seed {tr['seed']}"
        results = report(settings, summary["checkpoint"], settings["overrides"], line, train_seconds, t0,
                         {"rllib": {k: v for k, v in summary.items() if k != "env_config"}, "timesteps": steps * n})
        run.finish("completed")
        return results


def report(settings: dict[str, Any], model: str, overrides: dict[str, Any], run: str, train_seconds: float,
           t0: float, extra: dict[str, Any], curves: bool = False) -> dict[str, Any]:
    """Evaluate random, scripted and the trained ``model`` on the same held-out episodes; write
    ``results.json`` / ``results.md`` (and the learning curve) into the logdir; print the table."""
    from baselines.evaluate import (
        TEST_SEED,
        evaluate,
        format_table,
        load,
        plot_learning_curves,
    )

    logdir, label = settings["logdir"], settings["label"]
    scenario = settings["config"].scenario if "config" in settings else settings["scenario"]
    episodes = settings.get("eval_episodes", 20)
    evaluations = []
    for spec in ("random", "scripted", model):
        name, policy, env_overrides = load(spec, scenario, **overrides)
        evaluations.append(evaluate(policy, scenario, episodes, TEST_SEED,
                                    name=label if spec == model else name, **env_overrides))
    random_ev, scripted_ev, model_ev = evaluations
    s_r, s_s, s_m = random_ev.summary(), scripted_ev.summary(), model_ev.summary()
    gap = (s_m["return"][0] - s_r["return"][0]) / (s_s["return"][0] - s_r["return"][0])
    lq_ratio = s_m["last_quarter_distance"][0] / s_s["last_quarter_distance"][0]
    table = format_table(evaluations)
    total_seconds = time.time() - t0
    results = {
        "label": label, "backend": settings["backend"], **extra, "train_seconds": round(train_seconds, 1),
        "total_seconds": round(total_seconds, 1), "eval": {"episodes": episodes, "seed": TEST_SEED},
        "return_gap_fraction": gap, "last_quarter_distance_ratio": lq_ratio, "table": table,
        "policies": [e.to_dict() for e in evaluations],
    }
    rundir.write_json(logdir / "results.json", results)
    heading = (f"{label}, {scenario} / {model_ev.settings['obs_mode']}, {run}, train {train_seconds / 60:.1f} min "
               f"(total {total_seconds / 60:.1f} min); evaluation: {episodes} episodes, seed {TEST_SEED}")
    summary = (f"return gap closed: {100 * gap:.1f} % of random -> scripted; "
               f"last-quarter distance: {lq_ratio:.2f} x scripted's")
    rundir.atomic_write(logdir / "results.md", f"{heading}\n\n{table}\n\n{summary}\n")
    if curves:
        plot_learning_curves([logdir], logdir / "learning_curve.png", [random_ev, scripted_ev])
    print(f"\n{heading}\n{table}\n{summary}\nwrote {model}, {logdir / 'results.md'}", flush=True)
    return results


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Check everything, build the env and the model, then open the logdir and train (see the
    module docstring); bad input exits with status 2 before anything is written."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    try:
        if args.resume is True:
            args, continuing = resume_args(args, parser)
            argv = continuing.manifest["argv"]
            settings = resolve(args, continuing)
        else:
            settings = resolve(args)
        settings["eval_episodes"] = args.eval_episodes
        if settings["backend"] == "sb3":
            settings = prepare(settings)
    except (ValueError, TypeError, FileNotFoundError, ImportError) as exc:
        parser.error(str(exc))
    except KeyboardInterrupt:
        print("[train] interrupted before training started; nothing was written", file=sys.stderr)
        raise SystemExit(rundir.INTERRUPTED_EXIT) from None
    return train(settings, argv, progress_bar=not args.no_progress_bar)


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    main(sys.argv[1:])
