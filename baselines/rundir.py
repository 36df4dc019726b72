"""Run directories that never lose data: what ``train.py`` writes into ``--logdir``, and how.

* **Atomic outputs.** Every file a run writes goes to a temporary file beside its destination and
  is renamed over it (:func:`atomic_write`, :func:`atomic_path`): a reader, a crash or a second
  Ctrl-C sees the old file or the new one, never half of one.
* **The manifest** ``run.json`` (:class:`RunDirectory`): the command line, the run's config, the
  package versions, the seed, the status (``running``, ``completed``, ``interrupted``, ``failed``,
  ``aborted``), the start and end times, the agent timesteps requested, targeted and done, and one
  entry per session (a resumed run has several).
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
import json
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uav_pursuit_env.checks import output_dir

MANIFEST = "run.json"
#: Everything a train.py run may write into its logdir, whichever learner trains it (names or patterns).
OUTPUTS = (MANIFEST, "final_model.*", "best_model.*", "evaluations.json", "learning_curve.png", "results.json",
           "results.md", "history.json", "checkpoints", "checkpoint", "tb")
#: Checkpoints a run saves by default (at every quarter of it).
CHECKPOINTS = 4
#: Prefix of the temporary files of :func:`atomic_path` (a killed process may leave one behind).
TEMP_PREFIX = ".tmp-"
STATUSES = ("running", "completed", "interrupted", "failed", "aborted")
#: Exit status of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports it).
INTERRUPTED_EXIT = 130


def now() -> str:
    """The local time, ISO 8601 with its offset, to the second."""
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


# ---------------------------------------------------------------------------------------------
# atomic outputs
# ---------------------------------------------------------------------------------------------
@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so writers that go by the suffix work) to
    write into; on success it replaces ``path`` in one rename, on an exception it is removed."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f"{TEMP_PREFIX}{path.stem}-", suffix=path.suffix)
    os.close(fd)
    temp = Path(name)
    try:
        yield temp
        os.chmod(temp, 0o666 & ~_umask())  # mkstemp's 0600 -> what open() would have given
        os.replace(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` atomically; returns ``path``."""
    path = Path(path)
    with atomic_path(path) as temp:
        temp.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def write_json(path: str | os.PathLike, value: Any) -> Path:
    """``value`` as indented JSON, atomically."""
    return atomic_write(path, json.dumps(value, indent=1, default=str))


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

    def headline(self) -> str:
        """The first line a run prints: which of the three it is."""
        if self.mode == "resume":
            t = self.manifest["timesteps"]
            return (f"[train] resuming the {self.manifest['status']} run in {self.logdir} at {t['done']:,} of "
                    f"{t['target']:,} agent timesteps")
        if self.mode == "overwrite":
            return f"[train] replacing the run in {self.logdir} (--overwrite: removing {', '.join(self.remove)})"
        return f"[train] new run in {self.logdir}"


def plan(logdir: Path, overwrite: bool = False, resume: bool = False, final_model: str | None = None) -> Plan:
    """Check ``logdir`` for a run and decide what opening it does (see the module docstring);
    ``ValueError`` for a directory that may not be used. Creates, changes and removes nothing.
    ``final_model`` names the model file of the run being resumed (in the advice for a finished one)."""
    logdir = Path(logdir)
    if overwrite and resume:
        raise ValueError("--overwrite and --resume exclude each other: replace the run or continue it")
    if logdir.exists() and not logdir.is_dir():
        raise ValueError(f"logdir {str(logdir)!r} exists and is not a directory")
    entries = sorted(p.name for p in logdir.iterdir()) if logdir.is_dir() else []
    manifest = read_manifest(logdir) if entries else None
    if resume:
        if manifest is None:
            raise ValueError(f"--resume: logdir {str(logdir)!r} holds no train.py run (no {MANIFEST}); "
                             f"to continue from a model file, pass --resume MODEL.zip with a new --logdir")
        _check_resumable(logdir, manifest, final_model)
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


def _alive(session: dict[str, Any]) -> bool:
    """Whether the process of a ``running`` session still runs (on this host)."""
    if session.get("host") != socket.gethostname() or not isinstance(session.get("pid"), int):
        return False
    try:
        os.kill(session["pid"], 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _check_resumable(logdir: Path, manifest: dict[str, Any], final_model: str | None) -> None:
    if manifest["status"] == "completed":
        model = str(logdir / final_model) if final_model else "MODEL"
        raise ValueError(f"--resume: the run in {str(logdir)!r} is complete; to train its model further, start a "
                         f"new run from it: --resume {model!r} --logdir NEW_DIR")
    sessions = manifest.get("sessions") or [{}]
    if manifest["status"] == "running" and _alive(sessions[-1]):
        raise ValueError(f"--resume: the run in {str(logdir)!r} is running now (pid {sessions[-1]['pid']})")


# ---------------------------------------------------------------------------------------------
# the manifest of a run being made
# ---------------------------------------------------------------------------------------------
class RunDirectory:
    """The logdir of a run in progress and its manifest (every change written atomically)."""

    def __init__(self, plan_: Plan, manifest: dict[str, Any]) -> None:
        self.plan = plan_
        self.path = plan_.logdir
        self.manifest = manifest

    @classmethod
    def open(cls, plan_: Plan, argv: Sequence[str], backend: str, config: dict[str, Any], seed: int,
             versions: dict[str, str], timesteps: dict[str, int]) -> RunDirectory:
        """Create (or clear, or reopen) the logdir as ``plan_`` says and write the manifest with
        status ``running`` and a new session. ``timesteps``: ``requested``, ``target``, ``done``."""
        if plan_.mode == "overwrite":
            for name in plan_.remove:
                target = plan_.logdir / name
                shutil.rmtree(target) if target.is_dir() and not target.is_symlink() else target.unlink()
        plan_.logdir.mkdir(parents=True, exist_ok=True)
        session = {"started": now(), "ended": None, "status": "running", "from_timesteps": timesteps["done"],
                   "pid": os.getpid(), "host": socket.gethostname()}
        if plan_.mode == "resume":
            manifest = dict(plan_.manifest)
            manifest["sessions"] = [*manifest.get("sessions", []), session]
            manifest.update(status="running", ended=None)
            manifest["timesteps"] = {**manifest["timesteps"], "done": timesteps["done"]}
        else:
            manifest = {"format": 1, "status": "running", "command": " ".join(["python", "train.py", *argv]),
                        "argv": list(argv), "package_version": versions.get("uav_pursuit_env"), "versions": versions,
                        "backend": backend, "seed": seed, "config": config, "timesteps": dict(timesteps),
                        "started": session["started"], "ended": None, "sessions": [session]}
        run = cls(plan_, manifest)
        run.save()
        return run

    def save(self) -> None:
        write_json(self.path / MANIFEST, self.manifest)

    def progress(self, done: int) -> None:
        """Record ``done`` agent timesteps (after a checkpoint or the final model)."""
        self.manifest["timesteps"]["done"] = int(done)
        self.save()

    def finish(self, status: str, error: str | None = None) -> None:
        """End the session (and the run) with ``status``; ``error`` is kept for a failed run."""
        if status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
        ended = now()
        self.manifest.update(status=status, ended=ended)
        self.manifest["sessions"][-1].update(ended=ended, status=status,
                                             to_timesteps=self.manifest["timesteps"]["done"])
        if error is not None:
            self.manifest["error"] = error
        self.save()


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
