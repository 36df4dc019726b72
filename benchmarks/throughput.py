"""Throughput benchmark of uav-pursuit-env against mpe2 and VMAS.

Run ``python benchmarks/throughput.py`` (about 2-4 minutes) or ``--quick`` (about 1 minute);
``--json out.json`` also writes every figure. See ``benchmarks/README.md`` for what each column
means. Sections:

1. ``parallel`` -- the PettingZoo ParallelEnv (3 chasers) in truth / measurement / estimate modes,
   and mpe2 ``simple_tag`` (3 adversaries + 1 good agent, continuous actions, parallel API).
2. ``batched`` -- PursuitVecEnv (SB3 VecEnv, auto-reset) and the bare PursuitWorld at
   B = 1, 64, 1024 episodes of 3 chasers, measurement and estimate modes, the TorchRL-native
   ``PursuitTorchRLEnv`` at B = 1024 (with the ``torchrl`` extra: ``step_and_maybe_reset`` as
   TorchRL's collectors call it), and VMAS ``simple_tag`` with 1024 CPU envs.
3. ``training`` -- SB3 PPO ``learn()`` with PursuitVecEnv vs the SuperSuit path
   (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(num_cpus=0)``), same sub-env count.
4. ``scaling`` -- the bare world's cost per step as N grows (B fixed) and as B grows (N = 3),
   with log-log slopes.
5. ``coldstart`` -- the README's ten-line example, and the measurement-mode ParallelEnv's first
   ``reset`` + ``step``, each run as a fresh process twice with an empty numba cache directory of
   its own: seconds until it is done on a fresh install (everything compiled) and once cached, and
   how often it said it was compiling.
6. ``contention`` -- the bare PursuitWorld at B = 1024 (measurement and estimate modes) while a
   busy process spins on one core: the step on one numba thread and on all of them, timed in
   turn, and the threaded step's time over the serial one's (target at most 1.2x: threads that
   wait on a busy core must not cost more than they give).

Method: every action is drawn before timing (a pool cycled through); the first steps after
construction (the memory pass and a calibration run) are warm-up and not timed; each case is then
timed ``--reps`` times over a step count sized to the section budget, and the median rate is
reported. Episodes that end are reset inside the timed loop (ParallelEnv / mpe2: ``reset()`` when
``env.agents`` is empty; PursuitVecEnv: its own auto-reset; PursuitWorld: ``reset(done)``; VMAS:
``reset()`` when all envs are done, ``reset_at(i)`` otherwise), so their cost is included; the
``resets`` column counts them and ``reset ms`` gives the cost of one full reset, measured apart.
Memory: ``peak MiB`` is the tracemalloc peak (Python and NumPy allocations, *not* torch tensors)
over construction + reset + the warm-up steps; ``RSS MiB`` is the growth of the process's
resident set over the same span (Linux /proc; rough, the allocator keeps freed pages).

With the ``batched`` section the run ends with the estimate-mode tracker's arithmetic floor: its
flops per chaser-step, counted analytically (:mod:`benchmarks.tracker_flops`), the rate the B = 1024
world step does them at per CPU-second, and that rate's share of one core's DGEMM rate, measured in
the same run.
"""

from __future__ import annotations

import argparse
import gc
import itertools
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
import warnings
from dataclasses import asdict, dataclass
from typing import Any, Callable

import numba
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the sibling scripts

import uav_pursuit_env  # noqa: E402
from benchmarks.tracker_flops import tracker_flops  # noqa: E402
from uav_pursuit_env.envs.parallel import parallel_env  # noqa: E402
from uav_pursuit_env.scenarios import make_scenario  # noqa: E402
from uav_pursuit_env.world import PursuitWorld  # noqa: E402

SCENARIO = "cooperative"
POOL = 16  # pre-drawn action sets cycled through
MPE_MAX_CYCLES = 25  # mpe2's default episode length
VMAS_MAX_STEPS = 100  # BenchMARL's episode length for VMAS simple_tag

#: Target ratios against the peers (and truth mode against measurement mode, which it should
#: not trail: it has no sensors or filters); None: printed for information, no target set.
TARGETS = {
    "parallel_measurement_vs_mpe2": 8.0,
    "parallel_estimate_vs_mpe2": 2.0,
    "parallel_truth_vs_measurement": 1.0,
    "batched1024_measurement_vs_vmas": 10.0,
    "batched1024_estimate_vs_vmas": 1.0,
    "batched1024_torchrl_vs_pursuitvecenv": None,
    "ppo_pursuitvecenv_vs_supersuit": 2.0,
}
#: Targets of the cold start, seconds from the interpreter's start (empty numba cache unless
#: cached): the first reset + step of the measurement-mode ParallelEnv, and the README example's
#: first episode, fresh and cached.
COLD_START_TARGETS_S = {"env_cold": 5.0, "example_cold": 8.0, "example_cached": 1.5}
#: The most the threaded B = 1024 step may take, in multiples of the serial step's time, while a
#: busy process holds one core (the ``contention`` section).
CONTENTION_TARGET = 1.2
README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")


@dataclass
class Result:
    section: str
    name: str
    mode: str
    B: int  # episodes stepped per call
    N: int  # agents per episode
    env_steps_per_s: float = float("nan")
    agent_steps_per_s: float = float("nan")
    ms_per_call: float = float("nan")
    cpu_env_steps_per_s: float = float("nan")  # per second of this process's CPU time (all threads)
    spread: tuple[float, float] = (float("nan"), float("nan"))  # min/max env-steps/s over reps
    peak_mib: float = float("nan")
    rss_mib: float = float("nan")
    reset_ms: float = float("nan")
    resets: int = 0
    timed_calls: int = 0
    python_calls: int | None = None  # Python functions one call enters (python_calls); None: not counted
    note: str = ""


@dataclass
class Case:
    """A benchmark case: ``make(counter)`` builds and resets the env and returns ``(step, reset)``;
    ``step()`` advances B episodes by one step (resetting ended ones and counting them in
    ``counter["resets"]``), ``reset()`` resets every episode (timed apart, for ``reset ms``)."""

    section: str
    name: str
    mode: str
    B: int
    N: int
    make: Callable[[dict], tuple[Callable[[], None], Callable[[], None]]]
    note: str = ""


# ------------------------------------------------------------------------------------------------
# measurement
# ------------------------------------------------------------------------------------------------
def _rss_mib() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return float("nan")


def python_calls(step: Callable[[], None]) -> int:
    """How many Python functions the Python function ``step()`` enters, itself not counted: the
    interpreter overhead a call pays before and between its compiled kernels. NumPy's Python-level
    wrappers count; so does each numba kernel call, which numba's dispatcher reports to a profiler
    as one. The garbage collector is held off meanwhile (its finalisers would count), and a
    profiler already set is restored."""
    calls = 0

    def count(frame, event, arg):
        nonlocal calls
        calls += event == "call"

    gc.collect()
    collecting, previous = gc.isenabled(), sys.getprofile()
    gc.disable()
    sys.setprofile(count)
    try:
        step()
    finally:
        sys.setprofile(previous)
        if collecting:
            gc.enable()
    return calls - 1


def run_case(case: Case, budget: float, reps: int, mem_steps: int) -> Result:
    """Memory pass (also warm-up), calibration, then ``reps`` timed repetitions; median rate."""
    counter = {"resets": 0}
    gc.collect()
    rss0 = _rss_mib()
    tracemalloc.start()
    step, reset = case.make(counter)
    for _ in range(mem_steps):
        step()
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    rss1 = _rss_mib()
    calls = python_calls(step)

    # calibration (untimed warm-up): how many calls fit the budget
    k, t0 = 0, time.perf_counter()
    while k < 2 or (time.perf_counter() - t0 < min(0.3, 0.15 * budget) and k < 1000):
        step()
        k += 1
    per_call = (time.perf_counter() - t0) / k
    n = max(2, int(budget / reps / per_call))
    counter["resets"] = 0
    rates, cpu_rates = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        for _ in range(n):
            step()
        rates.append(n / (time.perf_counter() - t))
        cpu_rates.append(n / max(time.process_time() - c, 1e-9))
    resets = counter["resets"]
    t_reset = []
    for _ in range(3 if per_call < 0.05 else 1):
        t = time.perf_counter()
        reset()
        t_reset.append(time.perf_counter() - t)
    rate = statistics.median(rates)
    return Result(
        case.section, case.name, case.mode, case.B, case.N,
        env_steps_per_s=rate * case.B, agent_steps_per_s=rate * case.B * case.N, ms_per_call=1e3 / rate,
        cpu_env_steps_per_s=statistics.median(cpu_rates) * case.B, spread=(min(rates) * case.B, max(rates) * case.B),
        peak_mib=peak, rss_mib=rss1 - rss0,
        reset_ms=1e3 * statistics.median(t_reset), resets=resets, timed_calls=n * reps, python_calls=calls,
        note=case.note,
    )


# ------------------------------------------------------------------------------------------------
# cases: this package
# ------------------------------------------------------------------------------------------------
def parallel_case(mode: str) -> Case:
    def make(counter):
        env = parallel_env(SCENARIO, obs_mode=mode)
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        dim = env.world.action_dim
        pool = itertools.cycle([{a: rng.uniform(-1, 1, dim).astype(np.float32) for a in env.possible_agents}
                                for _ in range(POOL)])

        def step():
            if not env.agents:
                env.reset()
                counter["resets"] += 1
            env.step(next(pool))

        return step, env.reset

    return Case("parallel", "uav ParallelEnv", mode, 1, 3, make)


def vecenv_case(mode: str, B: int, section: str = "batched") -> Case:
    from uav_pursuit_env.envs.vector import PursuitVecEnv

    def make(counter):
        venv = PursuitVecEnv(SCENARIO, num_episodes=B, seed=0, obs_mode=mode)
        venv.reset()
        rng = np.random.default_rng(0)
        pool = itertools.cycle(list(rng.uniform(-1, 1, (POOL, venv.num_envs) + venv.action_space.shape).astype(np.float32)))

        def step():
            _, _, dones, _ = venv.step(next(pool))
            if dones.any():
                counter["resets"] += int(dones.sum()) // venv.n_agents  # auto-reset inside step

        return step, venv.reset

    return Case(section, "uav PursuitVecEnv", mode, B, 3, make)


def world_case(mode: str, B: int, N: int = 3, section: str = "batched", scenario: str = SCENARIO) -> Case:
    def make(counter):
        world = PursuitWorld(make_scenario(scenario, obs_mode=mode, n_chasers=N), batch_size=B)
        world.seed(0)
        world.reset()
        rng = np.random.default_rng(0)
        pool = itertools.cycle(list(rng.uniform(-1, 1, (min(POOL, 4),) + (B, N, world.action_dim))))

        def step():
            world.step(next(pool))
            if world.done.any():
                counter["resets"] += int(world.done.sum())
                world.reset(world.done.copy())

        return step, world.reset

    return Case(section, "uav PursuitWorld", mode, B, N, make)


# ------------------------------------------------------------------------------------------------
# cases: peers
# ------------------------------------------------------------------------------------------------
def _mpe2_simple_tag():
    """mpe2's ``simple_tag`` module: ``simple_tag_v4`` since mpe2 1.2, ``simple_tag_v3`` before."""
    try:
        from mpe2 import simple_tag_v4 as simple_tag
    except ImportError:
        from mpe2 import simple_tag_v3 as simple_tag
    return simple_tag


def mpe2_case() -> Case:
    simple_tag = _mpe2_simple_tag()

    def make(counter):
        env = simple_tag.parallel_env(num_good=1, num_adversaries=3, num_obstacles=2,
                                      continuous_actions=True, max_cycles=MPE_MAX_CYCLES)
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        pool = itertools.cycle([
            {a: rng.uniform(0, 1, env.action_space(a).shape).astype(np.float32) for a in env.possible_agents}
            for _ in range(POOL)])

        def step():
            if not env.agents:
                env.reset()
                counter["resets"] += 1
            env.step(next(pool))

        return step, env.reset

    return Case("parallel", "mpe2 simple_tag", "-", 1, 4, make, note=f"max_cycles={MPE_MAX_CYCLES}")


def vmas_case(B: int) -> Case:
    import torch
    import vmas

    def make(counter):
        env = vmas.make_env("simple_tag", num_envs=B, device="cpu", continuous_actions=True,
                            max_steps=VMAS_MAX_STEPS, seed=0, num_good_agents=1, num_adversaries=3, num_landmarks=2)
        env.reset()
        gen = torch.Generator().manual_seed(0)
        pool = itertools.cycle([
            [(torch.rand((B, env.get_agent_action_size(a)), generator=gen) * 2 - 1) * a.u_range for a in env.agents]
            for _ in range(POOL)])

        def step():
            _, _, dones, _ = env.step(next(pool))
            if dones.any():
                if dones.all():
                    env.reset()
                    counter["resets"] += B
                else:
                    for i in torch.nonzero(dones).flatten().tolist():
                        env.reset_at(i)
                        counter["resets"] += 1

        return step, env.reset

    return Case("batched", "VMAS simple_tag", "-", B, 4, make,
                note=f"cpu, torch threads={torch.get_num_threads()}, max_steps={VMAS_MAX_STEPS}")


# ------------------------------------------------------------------------------------------------
# training throughput
# ------------------------------------------------------------------------------------------------
def torchrl_case(mode: str, B: int) -> Case:
    """``PursuitTorchRLEnv`` at B episodes with the global state: one ``step_and_maybe_reset`` per
    call, the pre-drawn action written into ``("chasers", "action")``, finished episodes reset
    through the ``"_reset"`` masks, as TorchRL's collectors do."""
    import torch

    from uav_pursuit_env.envs.torchrl import GROUP, PursuitTorchRLEnv

    def make(counter):
        env = PursuitTorchRLEnv(SCENARIO, B, seed=0, obs_mode=mode)
        holder = {"td": env.reset()}
        rng = np.random.default_rng(0)
        shape = (POOL, B, env.n_agents, env.world.action_dim)
        pool = itertools.cycle(list(torch.as_tensor(rng.uniform(-1, 1, shape), dtype=torch.float32)))

        def step():
            td = holder["td"]
            td.set((GROUP, "action"), next(pool))
            out, holder["td"] = env.step_and_maybe_reset(td)
            done = out.get(("next", "done"))
            if done.any():
                counter["resets"] += int(done.sum())

        def reset():
            holder["td"] = env.reset()

        return step, reset

    return Case("batched", "uav PursuitTorchRLEnv", mode, B, 3, make, note=f"torch threads={torch.get_num_threads()}")


def training(B: int, n_steps: int, rollouts: int, reps: int, threads: int) -> list[Result]:
    """SB3 PPO ``learn()`` throughput with B episodes x 3 agents = 3B sub-envs on both paths.

    Torch runs with ``threads`` threads here (default 1: a small MLP gains nothing from more, and on a
    loaded machine torch's thread pool makes ``learn()`` several times slower and noisier)."""
    import supersuit as ss
    import torch
    from stable_baselines3 import PPO

    from uav_pursuit_env.envs.vector import PursuitVecEnv

    def ours():
        return PursuitVecEnv(SCENARIO, num_episodes=B, seed=0)

    def supersuit():
        vec = ss.pettingzoo_env_to_vec_env_v1(parallel_env(SCENARIO))
        return ss.concat_vec_envs_v1(vec, B, num_cpus=0, base_class="stable_baselines3")

    out = []
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    for name, make in (("PPO + PursuitVecEnv", ours), ("PPO + SuperSuit", supersuit)):
        venv = make()
        n_envs = venv.num_envs
        per_rollout = n_envs * n_steps
        torch.manual_seed(0)  # PPO(seed=...) would call venv.seed(), which SuperSuit's ConcatVecEnv lacks
        model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=per_rollout // 4, n_epochs=4,
                    device="cpu", verbose=0)
        model.learn(per_rollout)  # warm-up: first rollout and update, torch initialisation
        rates, cpu_rates = [], []
        for _ in range(reps):
            before = model.num_timesteps
            t, c = time.perf_counter(), time.process_time()
            model.learn(rollouts * per_rollout, reset_num_timesteps=False)
            rates.append((model.num_timesteps - before) / (time.perf_counter() - t))
            cpu_rates.append((model.num_timesteps - before) / (time.process_time() - c))
        venv.close()
        rate = statistics.median(rates)  # agent transitions (SB3 timesteps) per second
        out.append(Result("training", name, "measurement", B, 3, env_steps_per_s=rate / 3, agent_steps_per_s=rate,
                          ms_per_call=1e3 * n_envs / rate, cpu_env_steps_per_s=statistics.median(cpu_rates) / 3,
                          spread=(min(rates) / 3, max(rates) / 3),
                          timed_calls=rollouts * n_steps * reps,
                          note=f"{n_envs} sub-envs, n_steps={n_steps}, batch={per_rollout // 4}, n_epochs=4, "
                               f"torch threads={threads}"))
    torch.set_num_threads(previous_threads)
    return out


# ------------------------------------------------------------------------------------------------
# scaling
# ------------------------------------------------------------------------------------------------
#: The cold start's probes: name -> (what it times, its code).
_COLD_START_PROBES = {
    "example": ("the README example's first episode", """
import time
_start = time.perf_counter()
exec(compile(open({readme!r}).read().split("```python\\n", 1)[1].split("```", 1)[0], "README.md", "exec"), {{}})
print("probe-seconds", time.perf_counter() - _start)
"""),
    "env": ("parallel_env(measurement)'s first reset + step", """
import time
_start = time.perf_counter()
import uav_pursuit_env
env = uav_pursuit_env.parallel_env("cooperative", obs_mode="measurement")
env.reset(seed=0)
env.step({{a: env.action_space(a).sample() for a in env.agents}})
print("probe-seconds", time.perf_counter() - _start)
"""),
}


def cold_start() -> dict[str, Any]:
    """Two probes, each in a fresh process, twice, with an empty numba cache directory of its own:
    the README's ten-line example to the end of its first episode, and the first ``reset`` +
    ``step`` of the measurement-mode ParallelEnv. Wall seconds from the interpreter's start (import
    included), cold and cached, and the number of compile notices each run printed."""
    from uav_pursuit_env.compiled import COMPILE_NOTICE

    out: dict[str, Any] = {"targets_s": COLD_START_TARGETS_S}
    for probe, (_, code) in _COLD_START_PROBES.items():
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache, MPLBACKEND="Agg")
            for run in ("cold", "cached"):
                start = time.perf_counter()
                proc = subprocess.run([sys.executable, "-c", code.format(readme=README)], env=env,
                                      capture_output=True, text=True, check=True)
                out[f"{probe}_{run}_process_s"] = time.perf_counter() - start
                out[f"{probe}_{run}_probe_s"] = float(re.search(r"probe-seconds ([0-9.]+)", proc.stdout).group(1))
                out[f"{probe}_{run}_notices"] = proc.stderr.count(COMPILE_NOTICE)
    out["met"] = {key: out[f"{key}_process_s"] <= target for key, target in COLD_START_TARGETS_S.items()}
    return out


def print_cold_start(cs: dict[str, Any]) -> None:
    print("\nCold start (fresh process, own empty numba cache, then cached):")
    for probe, (name, _) in _COLD_START_PROBES.items():
        for run in ("cold", "cached"):
            key = f"{probe}_{run}"
            target = cs["targets_s"].get(key)
            verdict = "" if target is None else f"   target <= {target:g} s: {'MET' if cs['met'][key] else 'NOT MET'}"
            print(f"  {name}, {run}: {cs[key + '_process_s']:.1f} s after the process starts "
                  f"({cs[key + '_probe_s']:.1f} s in the probe), compile notices {cs[key + '_notices']}{verdict}")


#: A process that keeps one core busy for the given seconds (the ``contention`` section's competitor).
_SPINNER = ("import time\nprint('spinning', flush=True)\nend = time.perf_counter() + {seconds}\n"
            "while time.perf_counter() < end:\n    pass\n")


def _timed_steps(step: Callable[[], None], seconds: float) -> float:
    """Seconds per call of ``step()``, over as many calls as fit ``seconds`` (at least two)."""
    k, t0 = 0, time.perf_counter()
    while k < 2 or time.perf_counter() - t0 < seconds:
        step()
        k += 1
    return (time.perf_counter() - t0) / k


def contention(budget: float, reps: int) -> dict[str, Any] | None:
    """The B = 1024 world step serial (one numba thread) and threaded (every thread), timed in turn
    ``reps`` times for ``budget`` seconds each while a spinning process holds core 0 (pinned where
    the OS allows): per mode the median ms of each and the threaded step's time over the serial
    one's, against :data:`CONTENTION_TARGET`. None with a single numba thread."""
    threads = numba.get_num_threads()
    if threads < 2:
        return None
    out: dict[str, Any] = {"threads": threads, "target": CONTENTION_TARGET, "budget_s": budget, "reps": reps,
                           "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"), "modes": {}}
    for mode in ("measurement", "estimate"):
        step, _ = world_case(mode, 1024, section="contention").make({"resets": 0})
        for n in (1, threads):  # both builds compiled and warm before the clock starts
            numba.set_num_threads(n)
            step()
        seconds = 2 * reps * budget + 30.0  # outlives the timing; killed when it is done
        spinner = subprocess.Popen([sys.executable, "-c", _SPINNER.format(seconds=seconds)], stdout=subprocess.PIPE,
                                   text=True)
        try:
            spinner.stdout.readline()  # its interpreter is up and spinning before the clock starts
            try:
                os.sched_setaffinity(spinner.pid, {min(os.sched_getaffinity(0))})
            except (AttributeError, OSError):  # no affinity on this OS, or not allowed: it competes unpinned
                pass
            times: dict[str, list[float]] = {"serial": [], "threaded": []}
            for _ in range(reps):
                for name, n in (("serial", 1), ("threaded", threads)):
                    numba.set_num_threads(n)
                    times[name].append(_timed_steps(step, budget))
        finally:
            spinner.kill()
            spinner.communicate()
            numba.set_num_threads(threads)
        serial, threaded = (1e3 * statistics.median(times[k]) for k in ("serial", "threaded"))
        out["modes"][mode] = {"serial_ms": serial, "threaded_ms": threaded, "ratio": threaded / serial,
                              "met": bool(threaded / serial <= CONTENTION_TARGET)}
    return out


def print_contention(ct: dict[str, Any]) -> None:
    print(f"\nBeside a busy core (a spinning process on core 0; {ct['threads']} numba threads, OMP_WAIT_POLICY "
          f"{ct['omp_wait_policy']}): PursuitWorld B = 1024, threaded step over serial step:")
    for mode, m in ct["modes"].items():
        print(f"  {mode:11s} serial {m['serial_ms']:8.2f} ms  threaded {m['threaded_ms']:8.2f} ms  "
              f"{m['ratio']:.2f}x   target <= {ct['target']:g}x: {'MET' if m['met'] else 'NOT MET'}")


#: One core's double-precision matrix-multiply rate: NumPy's BLAS in a fresh process held to one
#: thread, best of five 1024 x 1024 products (GFLOP/s printed).
_DGEMM_PROBE = """
import time
import numpy as np
a = np.random.default_rng(0).random((1024, 1024))
b = a @ a
times = []
for _ in range(5):
    t = time.perf_counter()
    a @ b
    times.append(time.perf_counter() - t)
print(2 * 1024**3 / min(times) / 1e9)
"""


def one_core_gflops() -> float:
    """One core's DGEMM rate (GFLOP/s): the arithmetic peak a core reaches in practice."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", _DGEMM_PROBE], env=env, capture_output=True, text=True, check=True)
    return float(proc.stdout)


def tracker_floor(results: list[Result]) -> dict[str, Any] | None:
    """The estimate-mode tracker's analytic flops per chaser-step (:mod:`benchmarks.tracker_flops`)
    and what the B = 1024 world step makes of them: flops per second of its CPU time (all threads,
    the whole step's time charged to the tracker's flops alone) against one core's DGEMM rate."""
    step = find(results, "uav PursuitWorld", "estimate", 1024)
    if step is None:
        return None
    world = PursuitWorld(make_scenario(SCENARIO, obs_mode="estimate"), batch_size=1)
    world.seed(0)
    world.reset()
    count = tracker_flops(world)
    achieved = count.per_chaser_step * step.cpu_env_steps_per_s * step.N / 1e9
    peak = one_core_gflops()
    return {**asdict(count), "gflops_per_cpu_second": achieved, "core_gflops": peak, "fraction_of_core": achieved / peak}


def print_tracker_floor(floor: dict[str, Any]) -> None:
    print(f"\nThe tracker's arithmetic floor (estimate, PursuitWorld B = 1024): {floor['per_chaser_step'] / 1e3:.1f} kflop "
          f"per chaser-step, analytic (predict {floor['predict'] / 1e3:.1f}k; update {floor['update'] / 1e3:.1f}k on "
          f"{floor['measuring']:.2f} of the chasers; fusion {floor['fusion'] / 1e3:.1f}k per heard estimate, "
          f"{floor['heard']:.2f} a chaser);\n  the step does {floor['gflops_per_cpu_second']:.2f} GFLOP of it per CPU-second, "
          f"{100 * floor['fraction_of_core']:.1f} % of one core's DGEMM rate ({floor['core_gflops']:.1f} GFLOP/s, "
          f"measured now)")


def slope(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


#: The scaling section's axes: (name, scenario, what varies). ``N`` is the team of ``SCENARIO`` at N
#: chasers (one neighbour slot per other chaser, every chaser hearing every other), ``N bounded``
#: the swarm task at N (the 4 nearest heard: ``Scenario.neighbor_slots``), ``B`` the batch at N = 3.
SCALING_AXES = (("N", SCENARIO, "N"), ("N bounded", "swarm", "N"), ("B", SCENARIO, "B"))


def scaling(modes: list[str], ns: list[int], bs: list[int], b_fixed: int, budget: float, reps: int) -> dict[str, Any]:
    rows, fits = [], {}
    for mode in modes:
        for axis, scenario, varies in SCALING_AXES:
            times, values = [], ns if varies == "N" else bs
            for v in values:
                B, N = (b_fixed, v) if varies == "N" else (v, 3)
                r = run_case(world_case(mode, B, N, section="scaling", scenario=scenario), budget, reps, mem_steps=2)
                times.append(r.ms_per_call)
                rows.append({"mode": mode, "axis": axis, "B": B, "N": N, "ms_per_step": r.ms_per_call,
                             "us_per_agent_step": 1e3 * r.ms_per_call / (B * N), "peak_mib": r.peak_mib})
                print(f"  scaling {mode:11s} {axis:9s} B={B:5d} N={N:4d}: {r.ms_per_call:9.3f} ms/step  "
                      f"{1e3 * r.ms_per_call / (B * N):8.3f} us/agent-step", flush=True)
            fits[f"{mode}_{axis}"] = {"slope": slope(values, times),
                                      "slope_last_two": slope(values[-2:], times[-2:])}
    return {"rows": rows, "fits": fits}


# ------------------------------------------------------------------------------------------------
# report
# ------------------------------------------------------------------------------------------------
def fmt(x: float, width: int, prec: int = 0) -> str:
    if x != x:  # NaN
        return "-".rjust(width)
    return f"{x:{width},.{prec}f}"


def print_table(results: list[Result]) -> None:
    head = (f"{'section':9s} {'env':20s} {'mode':11s} {'B':>5s} {'N':>3s} {'env-steps/s':>12s} "
            f"{'agent-steps/s':>14s} {'ms/call':>9s} {'env-st/cpu-s':>12s} {'min..max env-steps/s':>23s} {'peak MiB':>9s} "
            f"{'RSS MiB':>8s} {'reset ms':>9s} {'resets':>6s} {'py calls':>8s}  note")
    print(head)
    print("-" * len(head))
    for r in results:
        print(f"{r.section:9s} {r.name:20s} {r.mode:11s} {r.B:5d} {r.N:3d} {fmt(r.env_steps_per_s, 12)} "
              f"{fmt(r.agent_steps_per_s, 14)} {fmt(r.ms_per_call, 9, 3)} {fmt(r.cpu_env_steps_per_s, 12)} "
              f"{fmt(r.spread[0], 11)}..{fmt(r.spread[1], 10)} {fmt(r.peak_mib, 9, 1)} {fmt(r.rss_mib, 8, 1)} "
              f"{fmt(r.reset_ms, 9, 2)} {r.resets:6d} {'-' if r.python_calls is None else r.python_calls:>8}  {r.note}")


def find(results: list[Result], name: str, mode: str, B: int | None = None) -> Result | None:
    for r in results:
        if r.name == name and r.mode == mode and (B is None or r.B == B):
            return r
    return None


def ratios(results: list[Result]) -> dict[str, dict[str, Any]]:
    def ratio(key, num, den, attr):
        if num is None or den is None:
            return key, {"ratio": None, "target": TARGETS[key], "met": None, "why": "peer or case missing"}
        value = getattr(num, attr) / getattr(den, attr)
        cpu = num.cpu_env_steps_per_s * num.N / (den.cpu_env_steps_per_s * den.N) if attr == "agent_steps_per_s" \
            else num.cpu_env_steps_per_s / den.cpu_env_steps_per_s
        target = TARGETS[key]
        return key, {"ratio": value, "cpu_ratio": cpu, "target": target,
                     "met": None if target is None else bool(value >= target), "unit": attr}

    mpe, vm = find(results, "mpe2 simple_tag", "-"), find(results, "VMAS simple_tag", "-", 1024)
    pz_measurement = find(results, "uav ParallelEnv", "measurement")
    pairs = [
        ratio("parallel_measurement_vs_mpe2", pz_measurement, mpe, "env_steps_per_s"),
        ratio("parallel_estimate_vs_mpe2", find(results, "uav ParallelEnv", "estimate"), mpe, "env_steps_per_s"),
        ratio("parallel_truth_vs_measurement", find(results, "uav ParallelEnv", "truth"), pz_measurement,
              "env_steps_per_s"),
        ratio("batched1024_measurement_vs_vmas", find(results, "uav PursuitVecEnv", "measurement", 1024), vm,
              "agent_steps_per_s"),
        ratio("batched1024_estimate_vs_vmas", find(results, "uav PursuitVecEnv", "estimate", 1024), vm,
              "agent_steps_per_s"),
        ratio("batched1024_torchrl_vs_pursuitvecenv", find(results, "uav PursuitTorchRLEnv", "measurement", 1024),
              find(results, "uav PursuitVecEnv", "measurement", 1024), "agent_steps_per_s"),
        ratio("ppo_pursuitvecenv_vs_supersuit", find(results, "PPO + PursuitVecEnv", "measurement"),
              find(results, "PPO + SuperSuit", "measurement"), "env_steps_per_s"),
    ]
    return dict(pairs)


def print_ratios(rat: dict[str, dict[str, Any]]) -> None:
    print("\nRatios against peers (same run):")
    for key, r in rat.items():
        target = "no target    " if r["target"] is None else f"target >= {r['target']:.0f}x"
        if r["ratio"] is None:
            print(f"  {key:34s}      n/a   {target}   ({r['why']})")
        else:
            verdict = "" if r["met"] is None else ("MET" if r["met"] else "NOT MET")
            print(f"  {key:34s} {r['ratio']:8.2f}x  {target}   {verdict:7s}  ({r['unit']}; "
                  f"per CPU-second {r['cpu_ratio']:.2f}x)")


def print_scaling(sc: dict[str, Any]) -> None:
    print("\nScaling of the bare PursuitWorld step (ms per step of B episodes):")
    for mode in sorted({row["mode"] for row in sc["rows"]}):
        for axis, _, varies in SCALING_AXES:
            rows = [r for r in sc["rows"] if r["mode"] == mode and r["axis"] == axis]
            if not rows:
                continue
            fit = sc["fits"][f"{mode}_{axis}"]
            fixed = "B" if varies == "N" else "N"
            cells = "  ".join(f"{varies}={r[varies]}: {r['ms_per_step']:.3f}" for r in rows)
            print(f"  {mode:11s} vs {axis:9s} ({fixed}={rows[0][fixed]}): {cells}   slope {fit['slope']:.2f} "
                  f"(last two points {fit['slope_last_two']:.2f})")
            if varies == "N":
                per_agent = [r["us_per_agent_step"] for r in rows]
                print(f"  {'':11s}    per agent-step: " + "  ".join(f"N={r['N']}: {u:.2f} us" for r, u in zip(rows, per_agent))
                      + f"   N={rows[-1]['N']} / N={rows[0]['N']}: {per_agent[-1] / per_agent[0]:.2f}x")


def have(module: str) -> bool:
    try:
        __import__(module)
        return True
    except ImportError as exc:
        print(f"[skip] {module} is not installed ({exc}); pip install 'uav-pursuit-env[bench]'", flush=True)
        return False


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="about 1 minute instead of about 2-4")
    p.add_argument("--json", metavar="PATH", help="also write all figures as JSON")
    p.add_argument("--budget", type=float, help="seconds of timed stepping per case (default 3, quick 0.5)")
    p.add_argument("--reps", type=int, help="timed repetitions per case, median reported (default 5, quick 3)")
    p.add_argument("--sections", default="parallel,batched,training,scaling,coldstart,contention",
                   help="comma-separated subset of parallel,batched,training,scaling,coldstart,contention")
    p.add_argument("--torch-threads", type=int,
                   help="torch threads for VMAS and PPO (default: torch's own for VMAS, 1 for PPO)")
    args = p.parse_args(argv)
    budget = args.budget or (0.5 if args.quick else 3.0)
    reps = args.reps or (3 if args.quick else 5)
    mem_steps = 3
    sections = set(args.sections.split(","))
    warnings.filterwarnings("ignore")
    if args.torch_threads:
        import torch

        torch.set_num_threads(args.torch_threads)
    t_start = time.perf_counter()
    package = os.path.dirname(uav_pursuit_env.__file__)
    meta = {"python": sys.version.split()[0], "numpy": np.__version__, "numba": numba.__version__,
            "platform": platform.platform(), "cpus": os.cpu_count(), "loadavg_start": os.getloadavg(),
            "budget_s": budget, "reps": reps, "quick": args.quick, "package": package}
    print(f"uav-pursuit-env throughput: budget {budget:.1f} s x median of {reps} reps per case; "
          f"numpy {np.__version__}, numba {numba.__version__}, {os.cpu_count()} cpus, "
          f"load {os.getloadavg()[0]:.2f}; package {package}", flush=True)

    cases: list[Case] = []
    if "parallel" in sections:
        cases += [parallel_case(m) for m in ("truth", "measurement", "estimate")]
        if have("mpe2"):
            cases.append(mpe2_case())
    if "batched" in sections:
        for mode in ("measurement", "estimate"):
            for B in (1, 64, 1024):
                cases.append(vecenv_case(mode, B))
                cases.append(world_case(mode, B))
        if have("torchrl"):
            cases += [torchrl_case(mode, 1024) for mode in ("measurement", "estimate")]
        if have("vmas"):
            cases.append(vmas_case(1024))
    results = []
    for case in cases:
        r = run_case(case, budget, reps, mem_steps)
        results.append(r)
        print(f"  {case.section:8s} {case.name:18s} {case.mode:11s} B={case.B:5d}: "
              f"{r.env_steps_per_s:12,.0f} env-steps/s  {r.agent_steps_per_s:13,.0f} agent-steps/s", flush=True)
    if "training" in sections:
        if have("stable_baselines3") and have("supersuit"):
            tr = training(B=4 if args.quick else 16, n_steps=32 if args.quick else 64,
                          rollouts=1 if args.quick else 2, reps=2 if args.quick else 3, threads=args.torch_threads or 1)
            results += tr
            for r in tr:
                print(f"  training {r.name:20s}: {r.env_steps_per_s:10,.0f} env-steps/s "
                      f"({r.agent_steps_per_s:,.0f} agent transitions/s)", flush=True)
    sc = None
    if "scaling" in sections:
        sb = 0.2 if args.quick else 1.0
        sc = scaling(["measurement"] if args.quick else ["measurement", "estimate"],
                     ns=[3, 10, 30, 100], bs=[1, 16, 64, 256, 1024], b_fixed=64, budget=sb, reps=3)

    cs = cold_start() if "coldstart" in sections else None
    ct = contention(0.5 if args.quick else 1.5, reps) if "contention" in sections else None

    print()
    print_table(results)
    rat = ratios(results)
    print_ratios(rat)
    floor = tracker_floor(results)
    if floor is not None:
        print_tracker_floor(floor)
    if sc is not None:
        print_scaling(sc)
    if cs is not None:
        print_cold_start(cs)
    if ct is not None:
        print_contention(ct)
    elapsed = time.perf_counter() - t_start
    meta["elapsed_s"] = elapsed
    meta["loadavg_end"] = os.getloadavg()
    print(f"\ntotal {elapsed:.0f} s; load average at end {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"meta": meta, "results": [asdict(r) for r in results], "ratios": rat, "scaling": sc,
                       "cold_start": cs, "contention": ct, "tracker_floor": floor, "targets": TARGETS}, f, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
