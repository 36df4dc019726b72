"""A rejected action, in the AEC and TorchRL faces: it raises when it is given, changes nothing,
and the next valid step is the step a twin env that never saw it takes, bit for bit."""

import numpy as np
import pytest

import uav_pursuit_env

torch = pytest.importorskip("torch")

#: Bad actions for one agent of the default task ((3,) actions): the error class and what its text says.
BAD = {
    "nan": (lambda dim: np.r_[np.nan, np.zeros(dim - 1)], ValueError, "must be finite"),
    "shape": (lambda dim: np.zeros(dim + 1), ValueError, "must have shape"),
    "bool": (lambda dim: np.zeros(dim, dtype=bool), TypeError, "real numeric"),
    "text": (lambda dim: "forward", TypeError, "numeric array"),
    "grad": (lambda dim: torch.zeros(dim, requires_grad=True), TypeError, "requires grad"),
}


def world_snapshot(world) -> tuple:
    """Everything a step moves: the vehicles, the step counters and the random draws."""
    return (world.chasers.copy(), world.target.copy(), world.steps.copy(), world.state().copy(),
            str(world.episode_seeds.drawn))


def assert_same_world(snapshot, world):
    for before, now in zip(snapshot, world_snapshot(world)):
        if isinstance(before, str):
            assert before == now
        else:
            np.testing.assert_array_equal(before, now)


# ---------------------------------------------------------------------------------------------
# AEC
# ---------------------------------------------------------------------------------------------
def aec_cycle(env, actions):
    """Every live agent acts once, in turn; returns what the last agent's ``last()`` gives."""
    for agent in list(env.agents):
        assert env.agent_selection == agent
        env.step(actions[agent])
    return env.last()


@pytest.mark.parametrize("kind", list(BAD))
@pytest.mark.parametrize("position", [0, 1, 2], ids=["first", "middle", "last"])
def test_aec_refuses_a_bad_action_when_given_and_keeps_nothing(kind, position):
    make, error, words = BAD[kind]
    env, twin = uav_pursuit_env.env(), uav_pursuit_env.env()
    for e in (env, twin):
        e.reset(seed=5)
    agents = env.possible_agents
    dim = env.action_space(agents[0]).shape[0]
    rng = np.random.default_rng(0)
    warmup = {a: rng.uniform(-1, 1, dim).astype(np.float32) for a in agents}
    aec_cycle(env, warmup), aec_cycle(twin, warmup)
    good = {a: rng.uniform(-1, 1, dim).astype(np.float32) for a in agents}
    for agent in agents[:position]:
        env.step(good[agent])
        twin.step(good[agent])
    world = env.unwrapped.world
    snapshot = world_snapshot(world)
    rewards = dict(env.rewards)
    bad_agent = agents[position]
    with pytest.raises(error, match=f"action for {bad_agent}.*{words}") as refused:
        env.step(make(dim))
    assert env.agent_selection == bad_agent and dict(env.rewards) == rewards
    assert_same_world(snapshot, world)
    # the parallel env refuses the same action for the same agent in the same words
    parallel = uav_pursuit_env.parallel_env()
    parallel.reset(seed=5)
    with pytest.raises(error) as parallel_refused:
        parallel.step({**good, bad_agent: make(dim)})
    assert str(refused.value) == str(parallel_refused.value)
    # the cycle goes on from where it stood, as the twin's, bit for bit, and goes on working
    for agent in agents[position:]:
        env.step(good[agent])
        twin.step(good[agent])
    for cycle in range(3):
        for a in agents:
            np.testing.assert_array_equal(env.observe(a), twin.observe(a))
        assert env.rewards == twin.rewards and env.agent_selection == twin.agent_selection
        assert_same_world(world_snapshot(twin.unwrapped.world), world)
        step = {a: rng.uniform(-1, 1, dim).astype(np.float32) for a in agents}
        aec_cycle(env, step), aec_cycle(twin, step)


def test_aec_still_steps_finished_agents_with_none():
    """The check leaves PettingZoo's dead-agent step alone: a finished episode takes ``None``."""
    env = uav_pursuit_env.env(max_steps=1)
    env.reset(seed=0)
    dim = env.action_space("chaser_0").shape[0]
    aec_cycle(env, {a: np.zeros(dim) for a in env.possible_agents})
    assert all(env.truncations.values())
    while env.agents:
        env.step(None)


# ---------------------------------------------------------------------------------------------
# TorchRL
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["grad", "nan", "shape"])
def test_torchrl_refuses_a_bad_action_at_once_and_keeps_nothing(kind):
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import step_mdp

    from uav_pursuit_env.envs.torchrl import GROUP, PursuitTorchRLEnv

    env, twin = PursuitTorchRLEnv(num_envs=2, seed=3), PursuitTorchRLEnv(num_envs=2, seed=3)
    shape = tuple(env.action_spec[GROUP, "action"].shape)
    td, twin_td = env.reset(), twin.reset()
    rng = np.random.default_rng(1)
    good = torch.as_tensor(rng.uniform(-1, 1, shape), dtype=torch.float32)
    bad = {"grad": good.clone().requires_grad_(True),
           "nan": torch.where(torch.arange(shape[-1]) == 1, torch.nan, good),
           "shape": good[..., :-1]}[kind]
    error, words = {"grad": (TypeError, "requires grad.*detach"), "nan": (ValueError, "must be finite"),
                    "shape": (ValueError, "must have shape")}[kind]
    snapshot = world_snapshot(env.world)
    with pytest.raises(error, match=words):
        env.step(td.clone().set((GROUP, "action"), bad))
    assert_same_world(snapshot, env.world)
    for _ in range(3):  # then the env steps as its twin, which never saw the bad action
        action = torch.as_tensor(rng.uniform(-1, 1, shape), dtype=torch.float32)
        td = env.step(td.set((GROUP, "action"), action))
        twin_td = twin.step(twin_td.set((GROUP, "action"), action.clone()))
        for key in td["next"].keys(include_nested=True, leaves_only=True):
            assert torch.equal(td["next", key], twin_td["next", key]), key
        td, twin_td = step_mdp(td), step_mdp(twin_td)
