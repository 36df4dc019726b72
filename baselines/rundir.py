"""Run directories that never lose data: what ``train.py`` writes into ``--logdir``, and how.

* **Atomic outputs.** Every file a run writes goes to a temporary file beside its destination and
  is renamed over it (:func:`uav_pursuit_env.checks.atomic_path`, :func:`write_json`): a reader, a
  crash or a second Ctrl-C sees the old file or the new one, never half of one.
* **The manifest** ``run.json`` (:class:`RunDirectory`): the command line, the run's config, the
  package versions, the seed, the status (``running``, ``completed``, ``interrupted``, ``failed``,
  ``aborted``), the start and end times, the agent timesteps requested, targeted and done, one
  entry per session (a resumed run has several), and every model file the run wrote with its
  sha256 and the timesteps it was trained for (:func:`unrecorded` says when a model file is not
  one of them), and the replay buffer saved beside them, if any.
* **One run at a time** (:class:`Lock`): a run holds the lock file ``run.lock`` in its logdir, made
  by an exclusive create, for its whole life, and removes it when it ends however it ends (a
  second Ctrl-C, a crash); a lock whose process no longer runs on this host is taken over. A
  second run into the same logdir is refused, naming the holder, even when both checked the
  directory before either wrote into it: what the directory holds is checked again under the lock.
* **An existing run is never overwritten by accident** (:func:`plan`): a ``--logdir`` that exists
  and is not empty is refused, unless ``--resume`` (continue the run it holds, from its saved
  model, to the timesteps it was started with) or ``--overwrite`` (remove the outputs of the run
  it holds -- only those; a directory holding anything else is refused) is given.
* **Interrupts** (:class:`Interrupts`): the first Ctrl-C asks training to stop at the next step;
  the caller saves a final model, keeps the evaluation curve so far and marks the run
  ``interrupted``; a second Ctrl-C marks it ``aborted`` and exits at once.

Nothing here knows an algorithm; ``train.py`` drives it.
"""

from __future__ import annotations

import contextlib
import datetime
import fnmatch
import hashlib
import json
import os
import shlex
import shutil
import signal
import socket
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uav_pursuit_env.checks import TEMP_PREFIX, atomic_write, output_dir

MANIFEST = "run.json"
#: The lock file a run holds in its logdir while it runs (:class:`Lock`).
LOCK = "run.lock"
#: Where a run keeps the replay buffer of its latest model (off-policy learners).
REPLAY_BUFFER = "replay_buffer.pkl"
#: Everything a train.py run may write into its logdir, whichever learner trains it (names or patterns).
OUTPUTS = (MANIFEST, LOCK, REPLAY_BUFFER, "final_model.*", "best_model.*", "final_target_model.*", "best_target_model.*",
           "evaluations.json", "learning_curve.png",
           "results.json", "results.md", "history.json", "checkpoints", "checkpoint", "tb")
#: Checkpoints a run saves by default (at every quarter of it).
CHECKPOINTS = 4
STATUSES = ("running", "completed", "interrupted", "failed", "aborted")
#: Exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED_EXIT = 130


class Refused(ValueError):
    """A logdir that cannot be opened now: another run holds it, or what it holds changed since
    the run's arguments were checked."""


def now() -> str:
    """The local time, ISO 8601 with its offset, to the second."""
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


# ---------------------------------------------------------------------------------------------
# outputs and their hashes
# ---------------------------------------------------------------------------------------------
def write_json(path: str | os.PathLike, value: Any) -> Path:
    """``value`` as indented JSON, atomically."""
    return atomic_write(path, json.dumps(value, indent=1, default=str))


def sha256(path: str | os.PathLike) -> str:
    """The hex SHA-256 of the file ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def run_of(path: str | os.PathLike) -> tuple[Path, dict[str, Any]] | None:
    """The run directory and manifest a file a run wrote belongs to: the ``run.json`` beside it, or
    one directory up (``checkpoints/``); None if neither holds a readable one."""
    path = Path(path).resolve()
    for directory in (path.parent, path.parent.parent):
        try:
            manifest = read_manifest(directory)
        except ValueError:
            manifest = None
        if manifest is not None:
            return directory, manifest
    return None


def unrecorded(model: str | os.PathLike) -> str | None:
    """Why no run vouches for the model file ``model``, or None if the ``run.json`` of its run
    directory records it with the sha256 it has now (it is the file its run wrote)."""
    found = run_of(model)
    key = None if found is None else Path(model).resolve().relative_to(found[0]).as_posix()
    record = None if found is None else found[1].get("models", {}).get(key)
    if record is None:
        return "no run.json beside it records its sha256"
    if record.get("sha256") != sha256(model):
        return "it is not the file its run wrote (its sha256 differs from the one run.json records)"
    return None


# ---------------------------------------------------------------------------------------------
# one run at a time: the lock
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Lock:
    """A run's hold on its logdir: the file ``run.lock``, created with ``O_CREAT | O_EXCL`` (so of
    two processes creating it at once, one succeeds) and naming its ``holder`` (pid, host, start).
    A lock whose process no longer runs on this host is stale: :meth:`take` takes it over, saying
    so. One of another host cannot be checked from here, and stands until removed by hand."""

    path: Path
    holder: dict[str, Any]

    @classmethod
    def take(cls, logdir: Path) -> Lock:
        """Hold ``logdir`` (an existing directory); :class:`Refused` naming the holder if another
        process holds it."""
        path = Path(logdir) / LOCK
        holder = {"pid": os.getpid(), "host": socket.gethostname(), "started": now()}
        for _ in range(3):  # a stale lock taken over, or a lock released, in between: try again
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
            except FileExistsError:
                found = _holder(path)
                if found is not None and not _stale(found):
                    raise Refused(_in_use(path, found)) from None
                if found is not None:
                    _take_over(path, found)
                continue
            with os.fdopen(fd, "w") as file:
                json.dump(holder, file)
            return cls(path, holder)
        raise Refused(f"logdir {str(logdir)!r}: its lock {str(path)!r} is taken and released by other processes "
                      f"as this one tries to take it; run the command again")

    def release(self) -> None:
        """Remove the lock file, if it is still this holder's."""
        if _holder(self.path) == self.holder:
            self.path.unlink(missing_ok=True)


def _holder(path: Path) -> dict[str, Any] | None:
    """Who holds the lock ``path``: its record (``{}`` while its holder has not written it yet, or
    if it is unreadable), None if there is no lock."""
    if not path.is_file():
        return None
    try:
        holder = json.loads(path.read_text())
    except FileNotFoundError:  # released in between
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return holder if isinstance(holder, dict) else {}


def _stale(holder: dict[str, Any]) -> bool:
    """Whether the lock of ``holder`` was left by a process that no longer runs on this host."""
    return holder.get("host") == socket.gethostname() and isinstance(holder.get("pid"), int) and not _alive(holder)


def _in_use(path: Path, holder: dict[str, Any]) -> str:
    logdir = str(path.parent)
    if not holder:
        return (f"logdir {logdir!r} is in use by another run (its lock {str(path)!r} names no holder yet); if no run "
                f"is starting there, remove it")
    said = (f"logdir {logdir!r} is in use by another run (pid {holder.get('pid')} on host {holder.get('host')!r}, "
            f"since {holder.get('started')}; its lock: {str(path)!r})")
    if holder.get("host") != socket.gethostname():
        said += "; a run on another machine cannot be checked from here: if it no longer runs, remove it"
    return said


def _take_over(path: Path, stale: dict[str, Any]) -> None:
    """Remove the stale lock ``path`` of ``stale`` -- moved aside first, so that of two processes
    taking it over at once only one removes it, and a fresh lock moved aside by mistake goes back."""
    aside = path.with_name(f"{TEMP_PREFIX}{LOCK}-{os.getpid()}")
    try:
        os.replace(path, aside)
    except FileNotFoundError:
        return  # another process took it over first
    if _holder(aside) == stale:
        print(f"[train] taking over the lock of pid {stale['pid']} on host {stale['host']!r} (since "
              f"{stale.get('started')}), which no longer runs", file=sys.stderr, flush=True)
    else:
        with contextlib.suppress(FileExistsError):
            os.link(aside, path)
    aside.unlink(missing_ok=True)


def _alive(holder: dict[str, Any]) -> bool:
    """Whether the process ``holder`` names still runs (on this host)."""
    if holder.get("host") != socket.gethostname() or not isinstance(holder.get("pid"), int):
        return False
    try:
        os.kill(holder["pid"], 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# ---------------------------------------------------------------------------------------------
# what a logdir holds, and what may be done with it
# ---------------------------------------------------------------------------------------------
def read_manifest(logdir: Path) -> dict[str, Any] | None:
    """The manifest of the run in ``logdir``, or None if it has none; ``ValueError`` if it is damaged."""
    path = Path(logdir) / MANIFEST
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"the manifest {str(path)!r} is damaged ({exc}); move the directory aside or pass "
                         f"another --logdir") from None
    if not isinstance(manifest, dict) or manifest.get("status") not in STATUSES:
        raise ValueError(f"the manifest {str(path)!r} is damaged (no valid status)")
    return manifest


def _describe(logdir: Path, manifest: dict[str, Any] | None) -> str:
    if manifest is None:
        return f"logdir {str(logdir)!r} is not empty"
    done = manifest.get("timesteps", {})
    return (f"logdir {str(logdir)!r} already holds a run ({manifest['status']}, started {manifest.get('started')}, "
            f"{done.get('done', 0):,} of {done.get('target', 0):,} agent timesteps)")


@dataclass(frozen=True)
class Plan:
    """What opening a logdir will do: ``mode`` is ``"new"`` (a missing or empty directory),
    ``"overwrite"`` (the outputs ``remove`` of an earlier run go first) or ``"resume"``
    (continue the run of ``manifest``)."""

    logdir: Path
    mode: str
    manifest: dict[str, Any] | None = None
    remove: tuple[str, ...] = field(default_factory=tuple)


def plan(logdir: Path, overwrite: bool = False, resume: bool = False, final_model: str | None = None) -> Plan:
    """Check ``logdir`` for a run and decide what opening it does (see the module docstring);
    ``ValueError`` for a directory that may not be used (:class:`Refused` if another run holds it).
    Creates, changes and removes nothing. ``final_model`` names the model file of the run being
    resumed (in the advice for a finished one)."""
    logdir = Path(logdir)
    if overwrite and resume:
        raise ValueError("--overwrite and --resume exclude each other: replace the run or continue it")
    if logdir.exists() and not logdir.is_dir():
        raise ValueError(f"logdir {str(logdir)!r} exists and is not a directory")
    holder = _holder(logdir / LOCK)
    if holder is not None and not _stale(holder):
        raise Refused(_in_use(logdir / LOCK, holder))
    return _decide(logdir, overwrite, resume, final_model)


def _decide(logdir: Path, overwrite: bool, resume: bool, final_model: str | None = None) -> Plan:
    """:func:`plan` for a directory no other run holds."""
    entries = sorted(p.name for p in logdir.iterdir() if p.name != LOCK) if logdir.is_dir() else []
    manifest = read_manifest(logdir) if entries else None
    if resume:
        if manifest is None:
            raise ValueError(f"--resume: logdir {str(logdir)!r} holds no train.py run (no {MANIFEST}); "
                             f"to continue from a model file, pass --resume MODEL.zip with a new --logdir")
        if manifest["status"] == "completed":
            model = shlex.quote(str(logdir / final_model)) if final_model else "MODEL"
            raise ValueError(f"--resume: the run in {str(logdir)!r} is complete; to train its model further, start a "
                             f"new run from it: --resume {model} --logdir NEW_DIR")
        output_dir("logdir", logdir)
        return Plan(logdir, "resume", manifest)
    if not entries:
        output_dir("logdir", logdir)
        return Plan(logdir, "new")
    if not overwrite:
        raise ValueError(f"{_describe(logdir, manifest)}; pass --resume to continue it, --overwrite to replace it, "
                         f"or another --logdir")
    foreign = [name for name in entries if not any(fnmatch.fnmatchcase(name, pattern) for pattern in OUTPUTS)
               and not name.startswith(TEMP_PREFIX)]
    if foreign:
        raise ValueError(f"--overwrite: logdir {str(logdir)!r} holds files train.py did not write {foreign}; "
                         f"it replaces runs only -- remove them or pass another --logdir")
    output_dir("logdir", logdir)
    return Plan(logdir, "overwrite", manifest, tuple(entries))


def _recheck(planned: Plan) -> Plan:
    """``planned`` decided again under the lock (what the logdir holds now); :class:`Refused` if it
    no longer holds: another run wrote into it since it was checked."""
    try:
        current = _decide(planned.logdir, planned.mode == "overwrite", planned.mode == "resume")
    except ValueError as exc:
        raise Refused(str(exc)) from None
    if current.mode == "resume" and current.manifest != planned.manifest:
        raise Refused(f"the run in {str(planned.logdir)!r} was continued by another process since this command "
                      f"checked it; run the command again")
    return current


# ---------------------------------------------------------------------------------------------
# the manifest of a run being made
# ---------------------------------------------------------------------------------------------
class RunDirectory:
    """The logdir of a run in progress and its manifest (every change written atomically); while
    it is open, its :class:`Lock` is held (``lock``: None for a directory not opened by :meth:`open`)."""

    def __init__(self, plan_: Plan, manifest: dict[str, Any], lock: Lock | None = None) -> None:
        self.plan = plan_
        self.path = plan_.logdir
        self.manifest = manifest
        self.lock = lock

    @classmethod
    def open(cls, plan_: Plan, argv: Sequence[str], backend: str, config: dict[str, Any], seed: int,
             versions: dict[str, str], timesteps: dict[str, int]) -> RunDirectory:
        """Take the logdir's lock, check it still holds what ``plan_`` found (:class:`Refused` if
        another run holds it or wrote into it since), clear or reopen it as the plan says and write
        the manifest with status ``running`` and a new session. ``timesteps``: ``requested``,
        ``target``, ``done``. The lock is held until :meth:`finish`."""
        plan_.logdir.mkdir(parents=True, exist_ok=True)
        lock = Lock.take(plan_.logdir)
        try:
            current = _recheck(plan_)
            for name in current.remove:
                target = current.logdir / name
                shutil.rmtree(target) if target.is_dir() and not target.is_symlink() else target.unlink()
            run = cls(current, _manifest(current, argv, backend, config, seed, versions, timesteps), lock)
            run.save()
        except BaseException:
            lock.release()
            raise
        return run

    def headline(self) -> str:
        """The first line a run prints: which of the three it is."""
        if self.plan.mode == "resume":
            t = self.manifest["timesteps"]
            return (f"[train] resuming the {self.plan.manifest['status']} run in {self.path} at {t['done']:,} of "
                    f"{t['target']:,} agent timesteps")
        if self.plan.mode == "overwrite":
            return f"[train] replacing the run in {self.path} (--overwrite: removing {', '.join(self.plan.remove)})"
        return f"[train] new run in {self.path}"

    def save(self) -> None:
        write_json(self.path / MANIFEST, self.manifest)

    def progress(self, done: int) -> None:
        """Record ``done`` agent timesteps (after a checkpoint or the final model)."""
        self.manifest["timesteps"]["done"] = int(done)
        self.save()

    def record_model(self, path: str | os.PathLike, timesteps: int) -> None:
        """Record the model file ``path`` (in the logdir), trained for ``timesteps``, with its sha256."""
        key = Path(path).resolve().relative_to(self.path.resolve()).as_posix()
        self.manifest.setdefault("models", {})[key] = {"sha256": sha256(path), "timesteps": int(timesteps)}
        self.save()

    def record_replay_buffer(self, path: str | os.PathLike, timesteps: int) -> None:
        """Record the replay buffer ``path`` (in the logdir) of the model trained for ``timesteps``."""
        key = Path(path).resolve().relative_to(self.path.resolve()).as_posix()
        self.manifest["replay_buffer"] = {"path": key, "sha256": sha256(path), "timesteps": int(timesteps)}
        self.save()

    def finish(self, status: str, error: str | None = None) -> None:
        """End the session (and the run) with ``status`` and release the lock; ``error`` is kept for
        a failed run."""
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        ended = now()
        self.manifest.update(status=status, ended=ended)
        self.manifest["sessions"][-1].update(ended=ended, status=status,
                                             to_timesteps=self.manifest["timesteps"]["done"])
        if error is not None:
            self.manifest["error"] = error
        try:
            self.save()
        finally:
            if self.lock is not None:
                self.lock.release()


def _manifest(current: Plan, argv: Sequence[str], backend: str, config: dict[str, Any], seed: int,
              versions: dict[str, str], timesteps: dict[str, int]) -> dict[str, Any]:
    """The manifest of a session opening ``current``: the run's own, or the resumed run's with a new session."""
    session = {"started": now(), "ended": None, "status": "running", "from_timesteps": timesteps["done"],
               "pid": os.getpid(), "host": socket.gethostname()}
    if current.mode == "resume":
        manifest = dict(current.manifest)
        manifest["sessions"] = [*manifest.get("sessions", []), session]
        manifest.update(status="running", ended=None)
        manifest["timesteps"] = {**manifest["timesteps"], "done": timesteps["done"]}
        return manifest
    return {"format": 1, "status": "running", "command": shlex.join(["python", "train.py", *argv]), "argv": list(argv),
            "package_version": versions.get("uav_pursuit_env"), "versions": versions, "backend": backend, "seed": seed,
            "config": config, "timesteps": dict(timesteps), "started": session["started"], "ended": None,
            "sessions": [session]}


# ---------------------------------------------------------------------------------------------
# Ctrl-C
# ---------------------------------------------------------------------------------------------
class Interrupts:
    """While active (``with Interrupts(on_abort) as stop:``), the first SIGINT sets
    ``stop.requested`` (training polls it and stops at its next step); a second one calls
    ``on_abort`` (mark the run aborted) and exits at once with status 130. Outside the main
    thread, where signals cannot be handled, it does nothing."""

    def __init__(self, on_abort: Callable[[], None] | None = None) -> None:
        self.requested = False
        self._on_abort = on_abort
        self._previous: Any = None
        self._active = False

    def _handle(self, signum: int, frame: Any) -> None:
        if not self.requested:
            self.requested = True
            print("\n[train] Ctrl-C: stopping after this step, saving the model and the evaluation curve "
                  "(Ctrl-C again to exit at once)", file=sys.stderr, flush=True)
            return
        print("\n[train] second Ctrl-C: exiting now", file=sys.stderr, flush=True)
        try:
            if self._on_abort is not None:
                self._on_abort()
        finally:
            os._exit(INTERRUPTED_EXIT)

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._active = True
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._active:
            signal.signal(signal.SIGINT, self._previous)
            self._active = False
