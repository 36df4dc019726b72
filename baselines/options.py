"""Command-line options a learner declares as the fields of its options dataclass, and the
bounds their values share: timestep counts and the memory of a rollout or replay buffer.

A learner's own options (``--vec`` of the Stable-Baselines3 learner, ``--address`` of the RLlib
one) are the fields of a frozen dataclass, each made with :func:`option`, which carries the help
text and how the command line writes the value; the field ``n_envs`` is the option ``--n-envs``.
``train.py`` adds them to its parser (:func:`add_options`), builds the dataclass from what was
given (:func:`given`; a field not given keeps its default) and refuses, naming who takes them,
options that only other learners declare. The dataclass checks its values in ``__post_init__``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from collections.abc import Callable, Collection
from typing import Any

from uav_pursuit_env.checks import positive_int

#: The most agent timesteps a run may ask for: weeks of training at the throughputs the README
#: measures; more cannot finish, and its validations and checkpoints would never come.
MAX_TIMESTEPS = 10**10
#: The most memory a run's rollout or replay buffer may take, as a fraction of this machine's
#: physical memory. The learning libraries allocate a buffer whole when they build the model, and
#: the system hands out its pages as it fills: one beyond the machine's memory fails at once with a
#: ``MemoryError``, one just below it fails hours in, when it fills (or the run is killed); the rest
#: is for the envs, the networks, the copies an update makes of the buffer and the machine's other work.
MEMORY_FRACTION = 0.5
#: The learning-rate schedules of every learner's ``lr_schedule`` hyperparameter: constant, or a
#: linear decay to zero over the run.
LR_SCHEDULES = ("constant", "linear")


def option(default: Any = None, help: str = "", *, type: Callable[[str], Any] | None = None, flag: bool = False,
           metavar: str | None = None) -> Any:
    """A dataclass field that is a command-line option: ``type`` parses its text (``flag``: an
    option without a value, ``True`` when given)."""
    return dataclasses.field(default=default, metadata={"help": help, "type": type, "flag": flag, "metavar": metavar})


def flag_of(name: str) -> str:
    """The command-line spelling of the field ``name``: ``n_envs`` -> ``--n-envs``."""
    return "--" + name.replace("_", "-")


def option_fields(options: type) -> tuple[dataclasses.Field, ...]:
    """The fields of the dataclass ``options`` made with :func:`option`."""
    return tuple(f for f in dataclasses.fields(options) if "help" in f.metadata)


def add_options(parser: argparse.ArgumentParser, options: type, skip: Collection[str] = ()) -> None:
    """Add every option field of ``options`` but those named in ``skip`` to ``parser``; one not
    given is absent from the parsed namespace (the field's default applies)."""
    for f in option_fields(options):
        if f.name in skip:
            continue
        meta = f.metadata
        if meta["flag"]:
            parser.add_argument(flag_of(f.name), action="store_true", default=argparse.SUPPRESS, help=meta["help"])
        else:
            parser.add_argument(flag_of(f.name), type=meta["type"], default=argparse.SUPPRESS, metavar=meta["metavar"],
                                help=meta["help"])


def given(namespace: argparse.Namespace, options: type) -> dict[str, Any]:
    """The option fields of ``options`` that ``namespace`` holds a value for (not None)."""
    return {f.name: getattr(namespace, f.name) for f in option_fields(options)
            if getattr(namespace, f.name, None) is not None}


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


def timesteps(name: str, value: Any) -> int:
    """A positive number of agent timesteps, at most :data:`MAX_TIMESTEPS`."""
    value = positive_int(name, value)
    if value > MAX_TIMESTEPS:
        raise ValueError(f"{name} must be at most {MAX_TIMESTEPS:,} agent timesteps (more cannot finish), got {value:.3g}")
    return value


def whole_rollouts(value: int, rollout: int) -> int:
    """``value`` rounded up to whole rollouts of ``rollout`` (at least one)."""
    return max(1, -(-value // rollout)) * rollout


def physical_memory() -> int:
    """Bytes of this machine's physical memory (``os.sysconf``)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(source: str, what: str, estimate: int) -> int:
    """``estimate`` (bytes of ``what``, a buffer the options ``source`` size) if it is within
    :data:`MEMORY_FRACTION` of :func:`physical_memory`, else a ``ValueError`` naming the options,
    the estimate and the bound."""
    total = physical_memory()
    bound = int(MEMORY_FRACTION * total)
    if estimate > bound:
        raise ValueError(f"{source}: {what} would take {_size(estimate)}, more than the bound of {_size(bound)} "
                         f"({MEMORY_FRACTION:.0%} of this machine's {_size(total)} of memory, "
                         f"baselines.options.MEMORY_FRACTION: a larger buffer fails with a MemoryError, or hours in "
                         f"as it fills); pass a smaller value")
    return estimate


def _size(count: float) -> str:
    """A number of bytes in the unit that keeps it below 1000 (``12.6 GB``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if count < 1000 or unit == "PB":
            return f"{count:.3g} {unit}"
        count /= 1000
