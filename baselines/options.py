"""Command-line options a learner declares as the fields of its options dataclass, and the
timestep counts they share.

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
from collections.abc import Callable, Collection
from typing import Any

from uav_pursuit_env.checks import positive_int

#: The most agent timesteps a run may ask for: weeks of training at the throughputs the README
#: measures; more cannot finish, and its validations and checkpoints would never come.
MAX_TIMESTEPS = 10**10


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
