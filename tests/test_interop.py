"""Interoperability with the libraries around the envs: observation dtypes, info dictionaries,
rendering convention and registration, as Gymnasium, PettingZoo and their users expect them."""

import importlib.util

import gymnasium
import numpy as np
import pytest

import uav_pursuit_env
from uav_pursuit_env import PursuitGymVectorEnv, PursuitVecEnv
from uav_pursuit_env.envs.gym_env import PursuitEnv
from uav_pursuit_env.scenarios import EstimationConfig, FaultConfig, LinkFaults, SensorFaults

pytest.importorskip("stable_baselines3")

VECTOR_ENVS = [PursuitVecEnv, PursuitGymVectorEnv]


def vector_reset(env):
    """A vector env's first observations, whichever API it has."""
    out = env.reset()
    return out[0] if isinstance(out, tuple) else out


def parallel_episode(obs_dtype: str, mode: str, steps: int = 30) -> tuple[list, list, list]:
    """Observations, states and rewards of a seeded episode under seeded random actions."""
    env = uav_pursuit_env.parallel_env("cooperative", obs_mode=mode, obs_dtype=obs_dtype, max_steps=steps)
    rng = np.random.default_rng(3)
    obs, _ = env.reset(seed=11)
    observations, states, rewards = [obs], [env.state()], []
    while env.agents:
        actions = {a: rng.uniform(-1.1, 1.1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        obs, reward, *_ = env.step(actions)
        observations.append(obs)
        states.append(env.state())
        rewards.append(reward)
    return observations, states, rewards


# ---------------------------------------------------------------------------------------------
# observation dtype
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("obs_dtype", ["float32", "float64"])
def test_every_env_hands_out_observations_of_its_spaces_dtype(obs_dtype):
    """float32 by default (as Gymnasium, MPE and VMAS), float64 on request, spaces to match."""
    dtype = np.dtype(obs_dtype)
    kwargs = {} if obs_dtype == "float32" else {"obs_dtype": obs_dtype}
    par = uav_pursuit_env.parallel_env("cooperative", **kwargs)
    obs, _ = par.reset(seed=0)
    step_obs = par.step({a: par.action_space(a).sample() for a in par.agents})[0]
    assert par.observation_space("chaser_0").dtype == dtype and par.state_space.dtype == dtype
    assert all(o.dtype == dtype for o in (*obs.values(), *step_obs.values(), par.state()))
    assert all(par.observation_space(a).contains(o) for a, o in step_obs.items())
    aec = uav_pursuit_env.env("cooperative", **kwargs)
    aec.reset(seed=0)
    assert aec.observe("chaser_0").dtype == dtype and aec.observation_space("chaser_0").dtype == dtype
    gym = gymnasium.make(uav_pursuit_env.GYM_ID, **kwargs)
    first, _ = gym.reset(seed=0)
    assert gym.observation_space.dtype == dtype and first.dtype == dtype
    assert gym.step(gym.action_space.sample())[0].dtype == dtype
    for cls in VECTOR_ENVS:
        venv = cls("cooperative", num_episodes=2, **kwargs)
        space = getattr(venv, "single_observation_space", venv.observation_space)
        assert space.dtype == dtype and vector_reset(venv).dtype == dtype


@pytest.mark.parametrize("mode", ["truth", "measurement", "estimate"])
def test_the_dtype_changes_only_the_observations_not_the_episode(mode):
    """The world computes in float64 either way: float32 observations are the float64 ones, rounded."""
    obs32, states32, rewards32 = parallel_episode("float32", mode)
    obs64, states64, rewards64 = parallel_episode("float64", mode)
    assert rewards32 == rewards64 and len(obs32) == len(obs64) == 31
    for o32, o64 in zip(obs32, obs64):
        assert all(np.array_equal(o32[a], o64[a].astype(np.float32)) for a in o64)
    assert all(np.array_equal(s32, s64.astype(np.float32)) for s32, s64 in zip(states32, states64))


@pytest.mark.parametrize("make", [
    lambda dtype: uav_pursuit_env.parallel_env(obs_dtype=dtype),
    lambda dtype: PursuitEnv(obs_dtype=dtype),
    lambda dtype: PursuitVecEnv(obs_dtype=dtype),
    lambda dtype: PursuitGymVectorEnv(obs_dtype=dtype),
])
@pytest.mark.parametrize("dtype", ["float16", "int32", None, "double precision"])
def test_a_bad_obs_dtype_is_refused_by_name(make, dtype):
    with pytest.raises(ValueError, match=r"obs_dtype must be one of \('float32', 'float64'\)"):
        make(dtype)


# ---------------------------------------------------------------------------------------------
# infos
# ---------------------------------------------------------------------------------------------
FAULTY = {"faults": FaultConfig(links=LinkFaults(loss=0.2), sensors=SensorFaults(dropout=0.1))}


@pytest.mark.parametrize("overrides", [{"obs_mode": "truth"}, {"obs_mode": "measurement", **FAULTY},
                                       {"obs_mode": "estimate", **FAULTY}], ids=["truth", "faults", "estimate"])
def test_reset_infos_have_the_step_infos_keys_with_the_initial_states_values(overrides):
    env = uav_pursuit_env.parallel_env("cooperative", **overrides)
    _, reset_infos = env.reset(seed=5)
    world = env.world
    slots = world.slots()[0]
    zero = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
    for i, (agent, info) in enumerate(reset_infos.items()):
        assert info["distance_to_slot"] == pytest.approx(np.linalg.norm(world.chasers[0, i, :3] - slots[i]), rel=1e-12)
        assert info["distance_to_target"] == pytest.approx(
            np.linalg.norm(world.chasers[0, i, :3] - world.target[0, :3]), rel=1e-12)
        assert info["pinned"] == bool(world.topology_at(world.time)[1][0, i] > 0)
        assert info["effort"] == 0.0 and not info["action_clipped"] and not info["command_saturated"]
    held_at_reset = world.filters.target_started[0].copy() if world.filters is not None else None
    _, _, _, _, step_infos = env.step(zero)
    held_after_step = world.filters.target_started[0] if world.filters is not None else None
    estimate_keys = {"target_estimation_error", "target_nees"}  # only agents holding a target estimate
    for i, agent in enumerate(env.possible_agents):
        for infos, held in ((reset_infos, held_at_reset), (step_infos, held_after_step)):
            assert (estimate_keys <= set(infos[agent])) == (held is not None and bool(held[i])), agent
        assert set(reset_infos[agent]) - estimate_keys == set(step_infos[agent]) - estimate_keys, agent
        common = set(reset_infos[agent]) & set(step_infos[agent])
        assert {k: type(reset_infos[agent][k]) for k in common} == {k: type(step_infos[agent][k]) for k in common}
    gym = gymnasium.make(uav_pursuit_env.GYM_ID)
    _, info = gym.reset(seed=0)
    assert set(info) == set(gym.step(gym.action_space.sample())[4])


def test_every_agent_gets_its_own_copy_of_every_array_in_its_infos():
    env = uav_pursuit_env.parallel_env("cooperative", obs_mode="estimate", **FAULTY)
    for infos in (env.reset(seed=0)[1], env.step({a: env.action_space(a).sample() for a in env.agents})[4]):
        arrays = [(agent, key, value) for agent, info in infos.items() for key, value in info.items()
                  if isinstance(value, np.ndarray)]
        assert {key for _, key, _ in arrays} >= {"adjacency", "delivered_adjacency", "slot_error"}
        for n, (agent, key, value) in enumerate(arrays):
            assert value.base is None or not any(np.shares_memory(value, other) for *_, other in arrays[n + 1:]), \
                (agent, key)
            assert not any(np.shares_memory(value, w) for w in vars(env.world).values() if isinstance(w, np.ndarray))
        infos["chaser_0"]["adjacency"][:] = -1.0  # a consumer that edits its copy touches nobody else's
        assert (infos["chaser_1"]["adjacency"] >= 0).all()


# ---------------------------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: uav_pursuit_env.parallel_env(render_mode="human", max_steps=3),
                                  lambda: gymnasium.make(uav_pursuit_env.GYM_ID, render_mode="human", max_steps=3)],
                         ids=["parallel", "gymnasium"])
def test_human_mode_renders_in_reset_and_step(monkeypatch, make):
    """Gymnasium's convention: a human-mode env draws itself; the window is fed the scene of every state."""
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from uav_pursuit_env.envs.render import SceneRenderer

    shown = []
    monkeypatch.setattr(SceneRenderer, "show", lambda self, frame: shown.append(frame))
    env = make()
    env.reset(seed=0)
    assert len(shown) == 1 and shown[0].ndim == 3
    space = env.action_space("chaser_0") if hasattr(env, "possible_agents") else env.action_space
    for k in range(3):
        action = space.sample()
        env.step({a: action for a in env.agents} if hasattr(env, "possible_agents") else action)
        assert len(shown) == k + 2
    assert not np.array_equal(shown[0], shown[-1])  # the scene moved on
    env.close()


# ---------------------------------------------------------------------------------------------
# registration
# ---------------------------------------------------------------------------------------------
def test_the_registered_time_limit_is_the_envs_own_episode_length():
    spec = gymnasium.spec(uav_pursuit_env.GYM_ID)
    assert spec.max_episode_steps == PursuitEnv().scenario.max_steps == 400
    wrapped = gymnasium.make(uav_pursuit_env.GYM_ID)
    raw = PursuitEnv()
    wrapped.reset(seed=2)
    raw.reset(seed=2)
    rng = np.random.default_rng(0)
    for step in range(1, 401):
        action = rng.uniform(-1, 1, raw.action_space.shape).astype(np.float32)
        *_, term, trunc, _ = wrapped.step(action)
        *_, raw_term, raw_trunc, _ = raw.step(action)
        assert (term, trunc) == (raw_term, raw_trunc) == (False, step == 400), step  # one limit, not two


def test_make_vec_builds_the_packages_vector_env():
    venv = gymnasium.make_vec(uav_pursuit_env.GYM_ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(venv, PursuitGymVectorEnv)
    assert venv.num_envs == venv.num_episodes == 4 and venv.scenario == uav_pursuit_env.make_scenario("pursuit")
    assert venv.single_observation_space == gymnasium.make(uav_pursuit_env.GYM_ID).observation_space
    short = gymnasium.make_vec(uav_pursuit_env.GYM_ID, num_envs=2, max_episode_steps=5, obs_mode="measurement")
    assert isinstance(short, PursuitGymVectorEnv) and short.scenario.max_steps == 5
    short.reset(seed=0)
    truncated = [short.step(short.action_space.sample())[3].all() for _ in range(5)]
    assert truncated == [False] * 4 + [True]
    team = gymnasium.make_vec(uav_pursuit_env.GYM_ID, num_envs=6, scenario="cooperative")
    assert team.num_episodes == 2 and team.n_agents == 3


def test_every_entry_point_runs_the_one_default_task():
    """``estimate`` mode, the three commands as the action: the task the RL table measures."""
    import pettingzoo

    default = uav_pursuit_env.make_scenario("cooperative")
    assert default == uav_pursuit_env.make_scenario() and default.obs_mode == "estimate" and default.message_dim == 0
    scenarios = {
        "parallel_env": uav_pursuit_env.parallel_env().scenario,
        "env": uav_pursuit_env.env().unwrapped.scenario,
        "raw_env": uav_pursuit_env.raw_env().unwrapped.scenario,
        "pettingzoo.make": pettingzoo.make("parallel", uav_pursuit_env.PETTINGZOO_ID).scenario,
        "PursuitVecEnv": PursuitVecEnv(num_episodes=1).scenario,
        "PursuitGymVectorEnv": PursuitGymVectorEnv(num_episodes=1).scenario,
    }
    if importlib.util.find_spec("torchrl") is not None:
        from uav_pursuit_env.envs.torchrl import PursuitTorchRLEnv

        scenarios["PursuitTorchRLEnv"] = PursuitTorchRLEnv().scenario
    assert {name: sc for name, sc in scenarios.items() if sc != default} == {}
    par = uav_pursuit_env.parallel_env()
    assert par.action_space("chaser_0") == gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32)


@pytest.mark.parametrize("mode", ["estimate", "truth"])
def test_the_default_action_is_the_three_commands_where_no_estimate_flows_over_the_broadcast(mode):
    par = uav_pursuit_env.parallel_env(obs_mode=mode)
    assert all(par.action_space(a) == gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32) for a in par.possible_agents)
    assert "message" not in par.layout.neighbor


def test_measurement_mode_sizes_the_broadcast_for_the_estimate_message():
    from uav_pursuit_env.sim.target_estimate import ESTIMATE_MESSAGE_DIM

    par = uav_pursuit_env.parallel_env(obs_mode="measurement")
    assert par.action_space("chaser_0").shape == (3 + ESTIMATE_MESSAGE_DIM,)


@pytest.mark.parametrize("kwargs, message", [
    ({"num_envs": 4, "scenario": "cooperative"}, "num_envs must be a positive multiple of the scenario's 3 chaser"),
    ({"num_envs": 2, "max_episode_steps": 5, "max_steps": 6}, "name the same episode length"),
])
def test_make_vec_refuses_inconsistent_sizes(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make_vec(uav_pursuit_env.GYM_ID, vectorization_mode="vector_entry_point", **kwargs)


# ---------------------------------------------------------------------------------------------
# finite observations
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides", [
    {}, {"seeker": "ground"},
    {"faults": FaultConfig(sensors=SensorFaults(outlier=0.2, dropout=0.3))},
    {"seeker": "ground", "estimation": EstimationConfig(target_filter="literal", fusion="none")},
], ids=["default", "ground-seeker", "glint-dropout", "ground-literal"])
def test_estimate_mode_observations_stay_finite_under_adversarial_actions(overrides):
    """Bang-bang actions flipping every few steps, out-of-range ones, and a filter broken on purpose:
    the 1-sigma entries (square roots of covariance diagonals) never turn NaN, because a filter whose
    covariance is no longer positive definite restarts before it is observed."""
    venv = PursuitVecEnv("cooperative", num_episodes=4, seed=0, obs_mode="estimate", max_steps=150, **overrides)
    rng = np.random.default_rng(0)
    obs = venv.reset()
    filters = venv.world.filters
    assert np.isfinite(obs).all()
    for k in range(320):
        if k == 100:  # a diverged own filter: negative variances
            filters.own.covariance[0, 0] = -np.eye(filters.own.covariance.shape[-1])
        flip = 1.0 if (k // 3) % 2 else -1.0
        actions = {0: rng.choice([-1.0, 1.0], venv.action_space.shape), 1: np.full(venv.action_space.shape, flip),
                   2: rng.uniform(-5.0, 5.0, venv.action_space.shape)}[k % 3]
        obs, _, _, infos = venv.step(np.tile(actions, (venv.num_envs, 1)))
        assert np.isfinite(obs).all(), k
        assert all(np.isfinite(info["terminal_observation"]).all() for info in infos if "terminal_observation" in info)
    assert filters.repairs >= 1
