"""Argument checks shared by every layer: each returns the value in canonical form or raises a
``TypeError`` / ``ValueError`` that names the argument and says what was expected. A message about
a NaN or an infinity says "non-finite". The output-path checks (:func:`output_file`,
:func:`output_dir`) run before any work and create nothing; the outputs themselves are written
whole or not at all (:func:`atomic_path`, :func:`atomic_write`)."""

from __future__ import annotations

import contextlib
import enum
import os
import tempfile
from pathlib import Path
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import numpy as np

_REAL = (int, float, np.integer, np.floating)


def shown(value: Any) -> str:
    """``value`` for a message: ``repr``, with ``non-finite`` before a NaN or an infinity."""
    try:
        bad = not bool(np.all(np.isfinite(value)))
    except TypeError:
        bad = False
    return f"non-finite {value!r}" if bad else repr(value)


def real(name: str, value: Any) -> float:
    """A real number (not a bool), or a ``TypeError`` naming ``name``; returns it as a float."""
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    return float(value)


def check_keywords(function: str, given: Iterable[str], accepted: Iterable[str]) -> None:
    """Refuse keyword names ``given`` outside ``accepted`` in Python's own wording, ``"<function>() got
    an unexpected keyword argument 'x'"`` (which callers such as TorchRL's ``GymEnv`` recognise and
    retry without the keyword), followed by the accepted names."""
    accepted = set(accepted)
    unknown = [name for name in given if name not in accepted]
    if not unknown:
        return
    first, rest = unknown[0], unknown[1:]
    also = f" (and {', '.join(map(repr, rest))})" if rest else ""
    raise TypeError(f"{function}() got an unexpected keyword argument {first!r}{also}; "
                    f"accepted: {sorted(accepted)}")



_C = TypeVar("_C", bound="Choice")


class Choice(str, enum.Enum):
    """Base of the package's modes (observation mode, seeker site, noise kind, formation frame): a
    ``str`` enumeration whose members equal their values and print as them (``str``, f-strings), so
    configurations, JSON and tables read the same as with plain strings; ``repr`` shows the member.
    A configuration turns a given value into a member once, at construction, with :meth:`parse`."""

    def __str__(self) -> str:
        return self.value

    __format__ = str.__format__

    @classmethod
    def parse(cls: type[_C], name: str, value: Any, allowed: Iterable[_C] | None = None) -> _C:
        """``value`` (a member or its value) as a member of ``allowed`` (default: every member),
        or a ``ValueError`` naming ``name`` and the choices."""
        choices = tuple(cls) if allowed is None else tuple(allowed)
        try:
            member = cls(value)
        except ValueError:
            member = None
        if member not in choices:
            given = value.value if isinstance(value, Choice) else value
            raise ValueError(f"{name} must be one of {tuple(c.value for c in choices)}, got {given!r}")
        return member


#: The observation dtypes an env can hand out (``obs_dtype``); the world computes in float64.
OBS_DTYPES = ("float32", "float64")


def observation_dtype(value: Any, name: str = "obs_dtype") -> np.dtype:
    """``"float32"`` or ``"float64"`` (or the NumPy type or dtype) as a NumPy dtype, else a
    ``ValueError`` naming ``name``."""
    try:
        dtype = np.dtype(value) if not isinstance(value, bool) and value is not None else None
    except TypeError:
        dtype = None
    if dtype is None or dtype.name not in OBS_DTYPES:
        raise ValueError(f"{name} must be one of {OBS_DTYPES}, got {value!r}")
    return dtype

def finite_positive(name: str, value: Any) -> float:
    """A finite number > 0 (``TypeError`` for a non-number, ``ValueError`` otherwise)."""
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite positive number, got {shown(value)}")
    return float(value)


def batch_policy(name: str, value: Any, signature: str) -> Any:
    """``value`` if it has a callable ``act_batch`` (a policy over a batch of episodes), else a
    ``TypeError`` naming ``name`` and the ``signature`` expected of it."""
    if not callable(getattr(value, "act_batch", None)):
        raise TypeError(f"{name} must have act_batch{signature}, got {type(value).__name__}")
    return value


def number(name: str, value: Any, low: float = -np.inf, high: float = np.inf, *, integer: bool = False,
           low_open: bool = False, high_open: bool = False, why: str = "") -> float | int:
    """A finite real number (an integer with ``integer``) in ``[low, high]`` (open at ``low`` with
    ``low_open``, at ``high`` with ``high_open``); ``TypeError`` for a non-number or a bool,
    ``ValueError`` naming the range (and ``why``, in parentheses after it) otherwise. A float comes
    back as a float (``-0.0`` as ``0.0``), an integer as an int."""
    kinds = (int, np.integer) if integer else _REAL
    what = "an integer" if integer else "a real number"
    if isinstance(value, bool) or not isinstance(value, kinds):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__} {value!r}")
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {shown(value)}")
    below = value <= low if low_open else value < low
    above = value >= high if high_open else value > high
    if below or above:
        opening, closing = "(" if low_open else "[", ")" if high_open else "]"
        reason = f" ({why})" if why else ""
        raise ValueError(f"{name} must lie in {opening}{low:g}, {high:g}{closing}{reason}, got {value!r}")
    return int(value) if integer else float(value) + 0.0


def probability(name: str, value: Any) -> float:
    """A probability in [0, 1], or a clear error naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise TypeError(f"{name} must be a probability (a number in [0, 1]), got {type(value).__name__}")
    if not (np.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {shown(value)}")
    return float(value)


def optional_positive(name: str, value: Any, upper: float = np.inf) -> float | None:
    """``None`` or a finite number in ``(0, upper]``."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, _REAL):
        raise TypeError(f"{name} must be None or a positive number, got {type(value).__name__}")
    if not (np.isfinite(value) and 0.0 < value <= upper):
        bound = "" if upper == np.inf else f" and at most {upper:g}"
        raise ValueError(f"{name} must be None or a finite positive number{bound}, got {shown(value)}")
    return float(value)


def positive_int(name: str, value: Any) -> int:
    """An integer >= 1 (not a bool), or a ``ValueError`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def float_array(values: Any, name: str, what: str) -> np.ndarray:
    """``values`` as a float array, or a clear error naming ``name`` (``what`` is the expectation)."""
    if isinstance(values, (str, bytes)) or values is None:
        raise TypeError(f"{name} must be {what}, got {type(values).__name__}")
    try:
        arr = np.asarray(values)
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"{name} must be {what}, got dtype {arr.dtype}")
        return arr.astype(float)
    except ValueError:  # ragged nested sequences
        raise ValueError(f"{name} must be {what}, got {values!r}") from None


def finite_array(values: Any, shape: tuple[int | None, ...], name: str) -> np.ndarray:
    """``values`` as a finite float array of ``shape`` (``None``: any length on that axis); a
    ``ValueError`` names the shape found or, for NaN/inf, says "non-finite" and where."""
    axes = ", ".join("N" if n is None else str(n) for n in shape)
    what = f"a finite ({axes}{',' if len(shape) == 1 else ''}) array"
    arr = float_array(values, name, what)
    if arr.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, arr.shape)):
        raise ValueError(f"{name} must be {what}, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        where = [tuple(i) if len(i) > 1 else i[0] for i in np.argwhere(bad).tolist()]
        raise ValueError(f"{name} must be {what}, got non-finite entries at {where}")
    return arr


def finite_tuple(values: Any, n: int, name: str) -> tuple[float, ...]:
    """``n`` finite numbers as a tuple of floats."""
    arr = float_array(values, name, f"{n} finite numbers").reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {shown(values) if arr.shape == (n,) else repr(values)}")
    return tuple(float(a) for a in arr)


def vectors(name: str, value: Any, dim: int) -> np.ndarray:
    """``value`` as a float array of shape ``(..., dim)``."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != dim:
        raise ValueError(f"{name} must have shape (..., {dim}), got shape {arr.shape}")
    return arr


# ---------------------------------------------------------------------------------------------
# output paths
# ---------------------------------------------------------------------------------------------
def _path(name: str, path: Any) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(path).__name__}")
    if str(path) == "":
        raise ValueError(f"{name} must be a path, got ''")
    return Path(path)


def _probe(name: str, directory: Path, path: Path) -> None:
    """Prove that a file can be created in the existing ``directory`` (and remove it)."""
    try:
        with tempfile.TemporaryFile(dir=directory, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ValueError(f"{name} {str(path)!r} is not writable: directory {str(directory)!r}: "
                         f"{exc.strerror or exc}") from None


def output_file(name: str, path: Any) -> Path:
    """A file that can be written: its directory exists and takes a new file, and ``path`` is not
    a directory. Creates nothing (a missing directory is an error, not created)."""
    path = _path(name, path)
    if path.is_dir():
        raise ValueError(f"{name} {str(path)!r} is a directory; expected the path of a file")
    parent = path.parent
    if not parent.exists():
        raise ValueError(f"{name} {str(path)!r} is not writable: directory {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise ValueError(f"{name} {str(path)!r} is not writable: {str(parent)!r} is not a directory")
    _probe(name, parent, path)
    return path


def output_dir(name: str, path: Any) -> Path:
    """A directory that exists and takes new files, or can be created (its nearest existing
    ancestor is a directory that takes new files). Creates nothing."""
    path = _path(name, path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{name} {str(path)!r} exists and is not a directory")
    ancestor = path
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{name} {str(path)!r} is not writable: {str(ancestor)!r} is not a directory")
    _probe(name, ancestor, path)
    return path


#: Prefix of the temporary files of :func:`atomic_path` (a killed process may leave one behind).
TEMP_PREFIX = ".tmp-"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so writers that go by the suffix work) to
    write into; on success it replaces ``path`` in one rename, on an exception it is removed. A
    reader, a crash or a failed write sees the old file or the new one, never half of one."""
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
    """Write ``data`` (text as UTF-8) to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    path = Path(path)
    with atomic_path(path) as temp:
        temp.write_bytes(data.encode() if isinstance(data, str) else data)
    return path
