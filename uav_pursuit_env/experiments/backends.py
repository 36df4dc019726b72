"""Where independent tasks run: in this process, over local worker processes, or on a Ray cluster.

The Monte Carlo harnesses (``python -m uav_pursuit_env.reproduce``, ``python -m baselines.evaluate``)
hand :func:`run_tasks` a picklable function and one argument tuple per task. Every task is
deterministic in its arguments (seeds travel with them), so all backends return the same results,
in the order given; only the wall-clock differs. Tasks in worker processes run the compiled kernels
on one thread (:func:`_one_thread`): the workers already fill the cores.

* ``"local"`` -- ``jobs == 1``: one after the other in this process; ``jobs > 1``: a
  ``ProcessPoolExecutor`` with ``jobs`` workers.
* ``"ray"`` -- each task is a Ray task (``ray.remote``): ``address=None`` starts a local Ray
  instance with ``jobs`` CPUs (or joins the one already initialised); ``address="auto"`` or
  ``"ray://host:10001"`` joins an existing cluster (``ray start --head`` on the head node).
  Needs the ``ray`` extra.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from ..checks import positive_int

BACKENDS = ("local", "ray")


def init_ray(address: str | None = None, num_cpus: int | None = None, py_modules: Sequence[str | Path] = ()):
    """The ``ray`` module, initialised: joined to ``address`` (``"auto"``: the cluster of ``ray start
    --head`` on this machine; ``"ray://host:10001"``: a remote one), or a new local instance with
    ``num_cpus`` CPUs (default: all) when ``address`` is None. A Ray instance this process already
    started or joined is reused as it is.

    ``py_modules`` are local package directories shipped to every worker (``runtime_env``), for
    code that is not pip-installed on the cluster, such as this repository's ``baselines``.
    """
    try:
        import ray
    except ImportError as err:  # pragma: no cover - depends on the installed extras
        raise ImportError("the ray backend needs Ray: pip install 'uav-pursuit-env[ray]'") from err
    if not ray.is_initialized():
        runtime_env = {"py_modules": [str(Path(m).resolve()) for m in py_modules]} if py_modules else None
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
        else:
            ray.init(address=address, log_to_driver=False, runtime_env=runtime_env)
    return ray


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[tuple],
    backend: str = "local",
    jobs: int = 1,
    address: str | None = None,
    on_result: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``[fn(*args) for args in tasks]``, computed on ``backend``; ``on_result(index, result)`` is
    called as each task finishes (for progress bars)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    positive_int("jobs", jobs)
    results: list[Any] = [None] * len(tasks)

    def done(i: int, value: Any) -> None:
        results[i] = value
        if on_result is not None:
            on_result(i, value)

    if backend == "ray":
        _run_ray(fn, tasks, jobs, address, done)
    elif jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_one_thread, fn, *args): i for i, args in enumerate(tasks)}
            for fut in as_completed(futures):
                done(futures[fut], fut.result())
    else:
        for i, args in enumerate(tasks):
            done(i, fn(*args))
    return results


def _run_ray(fn: Callable[..., Any], tasks: Iterable[tuple], jobs: int, address: str | None,
             done: Callable[[int, Any], None]) -> None:
    ray = init_ray(address, num_cpus=jobs)
    remote = ray.remote(_one_thread)
    pending = {remote.remote(fn, *args): i for i, args in enumerate(tasks)}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            done(pending.pop(ref), ray.get(ref))


def _one_thread(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` in a worker process, with numba's kernels on one thread (the results are
    bit-identical on any number: ``uav_pursuit_env.kernels``)."""
    import numba

    numba.set_num_threads(1)
    return fn(*args)
