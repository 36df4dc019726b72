"""The learners ``train.py`` trains and :mod:`baselines.evaluate` loads, reached by name.

A learner is a :class:`Learner`, defined in the module of its family -- one per learning library:
:mod:`baselines.learners.sb3` (PPO, SAC), :mod:`baselines.learners.torchrl` (MAPPO, IPPO),
:mod:`baselines.learners.rllib` (PPO) -- and named in :data:`REGISTRY` by its ``--algo`` and
``--backend``. A family's module is imported only when one of its learners is asked for, so a run
needs its own learner's library and no other (MAPPO trains without Stable-Baselines3).

Adding a learner takes one file and one line:

1. ``baselines/learners/<family>.py`` defines

   * its options: a frozen dataclass whose fields, made with :func:`baselines.options.option`, are
     the command-line options only this learner takes (``train.py`` adds them to its parser and
     refuses them, naming their owners, for every other learner), checked in ``__post_init__``;
   * ``prepare(request, options) -> Prepared``: every check of the run (:class:`Request`: what the
     common options asked for) and whatever can fail before the run directory exists (an env, a
     model); nothing is written;
   * ``learn(job, session) -> Trained``: train ``Prepared.job`` into ``session.run.path``, saving
     the final model there, validating with :class:`baselines.validation.Validation` and ending
     early when ``session.stop()`` says Ctrl-C asked for it;
   * ``load_policy(path, scenario=None, device="cpu")``: a saved model as a policy with
     ``act_batch``, ``reset``, ``name`` and ``overrides`` (the scenario overrides it was trained
     with), refusing a scenario of another observation layout;
   * ``reads(path)`` and ``inspect(path) -> SavedModel``: whether a path is a model it saved, and
     what that model was trained for;
   * ``NAME = Learner(...)`` gathering them.

2. One line in :data:`REGISTRY`: ``("<algo>", "<backend>"): "baselines.learners.<family>:NAME"``.

``python train.py --algo <algo>`` then trains it in a run directory (``--backend`` defaults to the
first line naming the algorithm) and ``python -m baselines.evaluate --policy RUN/<final model>``
tables what it saved. Learner modules import the shared pieces (:mod:`baselines.features`,
:mod:`baselines.policy_config`, :mod:`baselines.normalisation`, :mod:`baselines.shaping`,
:mod:`baselines.episodes`, :mod:`baselines.validation`, :mod:`baselines.rundir`), never
:mod:`baselines.evaluate`.
"""

from __future__ import annotations

import importlib
import shlex
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uav_pursuit_env.scenarios import Scenario

from .. import rundir
from ..checks import choice
from ..options import flag_of, option_fields

#: ``(--algo, --backend)`` -> ``"module:attribute"`` of its :class:`Learner`; the first line naming an
#: algorithm gives its default backend.
REGISTRY: dict[tuple[str, str], str] = {
    ("ppo", "sb3"): "baselines.learners.sb3:PPO",
    ("sac", "sb3"): "baselines.learners.sb3:SAC",
    ("mappo", "torchrl"): "baselines.learners.torchrl:MAPPO",
    ("ippo", "torchrl"): "baselines.learners.torchrl:IPPO",
    ("ppo", "rllib"): "baselines.learners.rllib:PPO",
}


@dataclass(frozen=True)
class Request:
    """What ``train.py``'s common options ask of any learner, each checked: the scenario preset and
    its overrides, the agent timesteps (None: the learner's default), the seed, the ``--device``
    text (the learner checks it), torch threads, the ``--hp`` values, the logdir (None: the
    learner's default name under ``runs/``) and whether to replace the run in it, and the plan of
    the run a bare ``--resume`` continues."""

    algo: str
    scenario: str
    overrides: dict[str, Any]
    timesteps: int | None
    seed: int
    device: str
    threads: int
    hyperparameters: dict[str, Any]
    logdir: Path | None = None
    overwrite: bool = False
    continuing: rundir.Plan | None = None

    def plan(self, name: str) -> tuple[Path, rundir.Plan]:
        """The logdir (``runs/<name>`` unless given) and what opening it will do."""
        logdir = self.logdir if self.logdir is not None else Path("runs") / name
        return logdir, self.continuing or rundir.plan(logdir, overwrite=self.overwrite)


@dataclass(frozen=True)
class Prepared:
    """A run whose every argument was checked, nothing written yet. ``train.py`` opens the run
    directory as ``plan`` says, records ``config`` (the run's settings as JSON values), ``seed``,
    ``versions`` and the agent timesteps (``requested``, ``target``, done from ``start``) in its
    manifest, prints ``notes`` and hands ``job`` (the learner's own typed settings) to
    :attr:`Learner.learn`. ``label`` names the trained policy in tables; ``scenario`` and
    ``overrides`` are the episodes it is evaluated on; ``team`` the team it flies in a
    pursuit-evasion game and ``opponent`` the frozen other team's spec (:func:`load_opponent`)."""

    plan: rundir.Plan
    label: str
    scenario: str
    overrides: dict[str, Any]
    config: dict[str, Any]
    seed: int
    versions: dict[str, str]
    requested: int
    start: int
    target: int
    job: Any
    notes: tuple[str, ...] = ()
    team: str = "chasers"
    opponent: str | None = None


@dataclass(frozen=True)
class Session:
    """What a learner trains into: the open run directory, ``stop()`` (True once Ctrl-C asked
    training to end at its next step) and whether to show a progress bar."""

    run: rundir.RunDirectory
    stop: Callable[[], bool]
    progress_bar: bool


@dataclass(frozen=True)
class Trained:
    """What :attr:`Learner.learn` made: the final ``model`` (its path), the agent ``timesteps`` it
    was trained for, a ``description`` of the run for the results heading, the training time, the
    ``record`` that ``results.json`` keeps of it, and whether a Ctrl-C ended it early."""

    model: str
    timesteps: int
    description: str
    train_seconds: float
    record: dict[str, Any]
    interrupted: bool = False


@dataclass(frozen=True)
class SavedModel:
    """What a saved model was trained for: its algorithm and scenario."""

    algo: str
    scenario: Scenario


@dataclass(frozen=True)
class Learner:
    """One ``--algo`` / ``--backend`` pair and what ``train.py`` and evaluation reach it by (see the
    module docstring). ``family`` names its library in messages; ``saves`` what it writes, in
    words; ``final_model`` the file its runs end with (None: its runs cannot be trained on from a
    model); ``continue_from`` (None: its runs do not continue in place) the model a bare
    ``--resume`` continues an unfinished run from; ``not_resumable`` why its runs can neither
    continue in place nor start from a model (``""``: they can one way or the other; its options
    then take ``resume``); ``stops_on_request`` whether ``learn`` polls ``session.stop`` (else
    Ctrl-C interrupts it at once); ``note`` is said when options it does not take are refused."""

    algo: str
    backend: str
    family: str
    options: type
    prepare: Callable[[Request, Any], Prepared]
    learn: Callable[[Any, Session], Trained]
    load_policy: Callable[..., Any]
    reads: Callable[[Path], bool]
    inspect: Callable[[Path], SavedModel]
    saves: str
    final_model: str | None = None
    continue_from: Callable[[rundir.Plan], Path] | None = None
    not_resumable: str = ""
    stops_on_request: bool = True
    note: str = ""

    @property
    def option_names(self) -> frozenset[str]:
        return frozenset(f.name for f in option_fields(self.options))


def algorithms() -> list[str]:
    return list(dict.fromkeys(algo for algo, _ in REGISTRY))


def backends() -> list[str]:
    return list(dict.fromkeys(backend for _, backend in REGISTRY))


def default_backend(algo: str) -> str:
    """The backend of the first registry line naming ``algo``."""
    return next(backend for name, backend in REGISTRY if name == algo)


def _load(reference: str) -> Learner:
    module, _, name = reference.partition(":")
    return getattr(importlib.import_module(module), name)


def find(algo: str, backend: str | None = None) -> Learner:
    """The learner of ``--algo`` and ``--backend`` (default: the algorithm's first), its module
    imported; a ``ValueError`` for a pair not registered, an ``ImportError`` naming the extra to
    install when its library is missing."""
    choice("--algo", algo, algorithms())
    backend = backend or default_backend(algo)
    choice("--backend", backend, backends())
    if (algo, backend) not in REGISTRY:
        own = [b for b in backends() if (algo, b) in REGISTRY]
        trained = []
        for other in own + [b for b in backends() if b not in own]:
            algos = [a for a, b in REGISTRY if b == other]
            trained.append(f"{' and '.join(algos)} train{'s' if len(algos) == 1 else ''} on --backend {other}")
        raise ValueError(f"--backend {backend} does not train --algo {algo}: {', '.join(trained)}")
    return _load(REGISTRY[algo, backend])


def available() -> Iterator[Learner]:
    """Every registered learner whose library is installed, in registry order (imported as reached)."""
    for reference in REGISTRY.values():
        try:
            yield _load(reference)
        except ImportError:
            continue


def reader(path: str | Path) -> Learner:
    """The learner whose saved models ``path`` is one of; a ``ValueError`` naming what the installed
    learners save (and which are not installed) when none reads it."""
    missing = []
    for (_, backend), reference in REGISTRY.items():
        try:
            learner = _load(reference)
        except ImportError as exc:
            missing.append(f"--backend {backend}: {exc}")
            continue
        if learner.reads(Path(path)):
            return learner
    forms = ", ".join(dict.fromkeys(learner.saves for learner in available()))
    absent = f" (not installed: {'; '.join(dict.fromkeys(missing))})" if missing else ""
    raise ValueError(f"{str(path)!r} is not a saved model: expected {forms}{absent}")


def load_opponent(spec: str, scenario: Scenario, team: str) -> Any:
    """The frozen other team a ``team`` policy trains or is evaluated against in the pursuit-evasion
    ``scenario``: ``"scripted"`` (the chasers'
    :class:`~uav_pursuit_env.control.scripted.ScriptedPolicy`) or a model a learner saved of the
    other team; a ``ValueError`` naming ``--opponent`` otherwise."""
    other = "target" if team == "chasers" else "chasers"
    if spec == "scripted":
        if other != "chasers":
            raise ValueError("--opponent scripted flies the chasers; the chasers face a target agent: give a model of "
                             "one (train.py --team target saves it)")
        from uav_pursuit_env.control.scripted import ScriptedPolicy

        return ScriptedPolicy(scenario)
    try:
        policy = reader(spec).load_policy(Path(spec), scenario=scenario)
    except (ValueError, FileNotFoundError) as exc:
        raise ValueError(f"--opponent: {exc}") from None
    flies = getattr(policy, "team", "chasers")
    if flies != other:
        raise ValueError(f"--opponent {spec!r} flies the {flies}; --team {team} trains against the {other}")
    return policy


def resume_source(learner: Learner, algo: str, path: Path) -> SavedModel:
    """What the ``--resume`` model ``path`` holds; a model another learner saved, or of another
    algorithm, is refused naming both."""
    try:
        source = reader(path)
    except ValueError as exc:
        raise ValueError(f"--resume: {exc}") from None
    saved = source.inspect(path)
    if saved.algo != algo or source.backend != learner.backend:
        raise ValueError(f"--resume {str(path)!r} is a {source.saves} of {saved.algo}, but --algo is {algo!r}"
                         f"{'' if saved.algo != algo else f' --backend {learner.backend}'}: a run resumes from a "
                         f"model of its own algorithm")
    return saved


def refuse_options(learner: Learner, given: Sequence[str]) -> None:
    """A ``ValueError`` for the options ``given`` (field names) that ``learner`` does not take,
    saying which learners' backends do."""
    foreign = [name for name in given if name not in learner.option_names]
    if not foreign:
        return
    owners: dict[str, list[str]] = {}
    for other in available():
        for name in foreign:
            if name in other.option_names and other.backend not in owners.setdefault(name, []):
                owners[name].append(other.backend)
    groups: dict[tuple[str, ...], list[str]] = {}
    for name in foreign:
        groups.setdefault(tuple(sorted(owners.get(name, []))), []).append(flag_of(name))
    said = "; ".join(f"{', '.join(flags)} only appl{'ies' if len(flags) == 1 else 'y'} to --backend {' or '.join(by)}"
                     for by, flags in groups.items())
    flags = [flag_of(name) for name in foreign]
    note = f": {learner.note}" if learner.note else ""
    raise ValueError(f"{', '.join(flags)} do{'es' if len(flags) == 1 else ''} not apply to --algo {learner.algo} "
                     f"(--backend {learner.backend}{note}): {said}")


def continuation_refused(learner: Learner, logdir: Path) -> str:
    """Why a bare ``--resume`` of ``learner``'s run in ``logdir`` is refused, and what to do instead."""
    if learner.not_resumable:
        return f"--resume: the run in {str(logdir)!r} is a {learner.backend} run; {resume_refused(learner)}"
    families = " and ".join(sorted({other.family for other in available() if other.continue_from is not None})) or "no"
    hint = ""
    if learner.final_model is not None:
        model = shlex.quote(str(logdir / learner.final_model))
        hint = (f"; start a new run from one of its models instead: --resume {model} (or a checkpoint) --logdir "
                f"NEW_DIR with the run's own arguments (run.json: command)")
    return (f"--resume: the run in {str(logdir)!r} is a {learner.backend} run; only {families} runs continue in place "
            f"(its checkpoints are in {str(logdir / 'checkpoints')!r}){hint}")


def resume_refused(learner: Learner) -> str:
    """Why ``learner``'s runs cannot be resumed at all (its :attr:`Learner.not_resumable`)."""
    return f"{learner.family} runs cannot be resumed: {learner.not_resumable}"
