"""TorchRL: the native batched env (specs, equality with the world, partial resets, seeding, bad
input), TorchRL's own wrappers around the PettingZoo and Gymnasium envs, and the MAPPO / IPPO
baselines (train, save, reload, refuse)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torchrl = pytest.importorskip("torchrl")
import gymnasium  # noqa: E402
import torch  # noqa: E402
from torchrl.envs import GymEnv, GymWrapper, PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import uav_pursuit_env  # noqa: E402
from uav_pursuit_env.envs.torchrl import GROUP, INFO_FIELDS, PursuitTorchRLEnv  # noqa: E402
from uav_pursuit_env.scenarios import make_scenario  # noqa: E402
from uav_pursuit_env.world import PursuitWorld  # noqa: E402
from uav_pursuit_env.sim.agents import agent_names  # noqa: E402

pytestmark = pytest.mark.usefixtures("training_threads")  # conftest: their results must not depend on the load
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # baselines/ lives at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))


def random_actions(rng, world, low=-1.1, high=1.1):
    """Actions (B, N, A) with some entries outside [-1, 1] (clipped and flagged by the world), exact in
    float32, so that float32 and float64 envs fly the same commands."""
    return rng.uniform(low, high, (world.batch_size, world.n, world.action_dim)).astype(np.float32).astype(np.float64)


# ---------------------------------------------------------------------------------------------
# the native env
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_check_env_specs_on_the_native_env(dtype):
    env = PursuitTorchRLEnv("cooperative", 4, seed=0, dtype=dtype, max_steps=2)
    check_env_specs(env, seed=0, break_when_any_done="both")  # episodes end (and reset) within the rollout
    assert env.batch_size == torch.Size([4])
    obs = env.observation_spec[GROUP, "observation"]
    assert obs.shape == (4, 3, env.layout.size) and obs.dtype == dtype
    assert env.full_action_spec[GROUP, "action"].shape == (4, 3, env.world.action_dim)
    assert env.full_reward_spec[GROUP, "reward"].shape == (4, 3, 1)
    assert set(env.done_keys) == {"done", "terminated", "truncated", (GROUP, "done"), (GROUP, "terminated"),
                                  (GROUP, "truncated")}
    assert env.observation_spec["state"].shape == (4, env.world.state_dim)
    assert set(env.observation_spec[GROUP, "info"].keys()) == set(INFO_FIELDS)
    assert env.group_map == {GROUP: agent_names(3)}


def test_episodes_equal_the_worlds_own_for_the_same_seed_and_actions():
    overrides = {"obs_mode": "estimate", "max_steps": 25}
    env = PursuitTorchRLEnv("cooperative", 3, seed=7, dtype=torch.float64, **overrides)
    env32 = PursuitTorchRLEnv("cooperative", 3, seed=7, **overrides)
    world = PursuitWorld(make_scenario("cooperative", **overrides), 3)
    world.seed(7)
    obs = world.reset()
    td, td32 = env.reset(), env32.reset()
    assert np.array_equal(td[GROUP, "observation"].numpy(), obs)
    assert np.array_equal(td32[GROUP, "observation"].numpy(), obs.astype(np.float32))
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(60):  # two full episodes and the start of a third, auto-reset by TorchRL
        actions = random_actions(rng, world)
        td.set((GROUP, "action"), torch.as_tensor(actions))
        td32.set((GROUP, "action"), torch.as_tensor(actions, dtype=torch.float32))
        out, td = env.step_and_maybe_reset(td)
        out32, td32 = env32.step_and_maybe_reset(td32)
        obs, rewards, terminated, truncated, info = world.step(actions)
        nxt = out["next"]
        assert np.array_equal(nxt[GROUP, "observation"].numpy(), obs)
        assert np.array_equal(nxt[GROUP, "reward"].numpy()[..., 0], rewards)
        assert np.array_equal(nxt["terminated"].numpy()[:, 0], terminated)
        assert np.array_equal(nxt["truncated"].numpy()[:, 0], truncated)
        assert np.array_equal(nxt[GROUP, "done"].numpy()[..., 0], np.repeat((terminated | truncated)[:, None], 3, 1))
        assert np.array_equal(nxt["state"].numpy(), world.state())
        assert np.array_equal(nxt[GROUP, "info", "distance_to_slot"].numpy()[..., 0], info.distance_to_slot)
        assert np.array_equal(nxt[GROUP, "info", "action_clipped"].numpy()[..., 0], info.action_clipped)
        assert np.array_equal(out32["next", GROUP, "observation"].numpy(), obs.astype(np.float32))
        assert np.array_equal(out32["next", GROUP, "reward"].numpy()[..., 0], rewards.astype(np.float32))
        if world.done.any():
            resets += int(world.done.sum())
            obs = world.reset(world.done.copy())
        assert np.array_equal(td[GROUP, "observation"].numpy(), obs)  # the next step starts from here
        assert not td["done"].any()
    assert resets == 6


def test_partial_reset_starts_exactly_the_masked_episodes():
    env = PursuitTorchRLEnv("cooperative", 4, seed=1, dtype=torch.float64)
    twin = PursuitWorld(env.scenario, 4)
    twin.seed(1)
    td = env.reset()
    twin.reset()
    rng = np.random.default_rng(1)
    for _ in range(5):
        actions = random_actions(rng, twin)
        td.set((GROUP, "action"), torch.as_tensor(actions))
        _, td = env.step_and_maybe_reset(td)
        twin.step(actions)
    mask = np.array([True, False, True, False])
    for key, value in (("_reset", torch.as_tensor(mask)[:, None]),
                       ((GROUP, "_reset"), torch.as_tensor(mask)[:, None, None].expand(4, 3, 1))):
        before = env.world.chasers.copy()
        expected = twin.reset(mask)
        out = env.reset(td.clone().set(key, value))
        assert np.array_equal(env.world.steps, np.where(mask, 0, 5))
        assert np.array_equal(env.world.chasers[~mask], before[~mask])
        assert not np.array_equal(env.world.chasers[mask], before[mask])
        assert np.array_equal(out[GROUP, "observation"].numpy(), expected)
        assert np.array_equal(out["state"].numpy(), twin.state())
        assert not out["done"].any()
        twin.steps[:] = np.where(mask, 5, twin.steps)  # the second mask restarts the same episodes
        env.world.steps[:] = np.where(mask, 5, env.world.steps)


def test_same_seed_same_episodes_and_no_state_on_request():
    a, b = (PursuitTorchRLEnv("cooperative", 2, seed=3) for _ in range(2))
    torch.manual_seed(0)
    ra = a.rollout(10)
    torch.manual_seed(0)
    rb = b.rollout(10)
    assert (ra == rb).all()
    a.set_seed(4)
    assert not torch.equal(a.reset()[GROUP, "observation"], ra[GROUP, "observation"][:, 0])
    lean = PursuitTorchRLEnv("cooperative", 2, seed=3, state=False)
    assert "state" not in lean.observation_spec.keys()
    check_env_specs(lean, seed=0)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"device": "nonsense"}, ValueError, "device 'nonsense' is not a torch device"),
    ({"device": 3.5}, TypeError, "device must be a torch device"),
    ({"dtype": torch.int32}, ValueError, "dtype must be torch.float32 or torch.float64"),
    ({"num_envs": 0}, ValueError, "num_envs must be a positive integer"),
    ({"state": "yes"}, TypeError, "state must be True or False"),
    ({"obs_mode": "psychic"}, ValueError, "obs_mode"),
])
def test_bad_arguments_are_refused_by_name(kwargs, error, message):
    with pytest.raises(error, match=message):
        PursuitTorchRLEnv("cooperative", **{"num_envs": 2, **kwargs})


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_a_device_this_machine_lacks_is_refused_before_anything_runs():
    with pytest.raises(ValueError, match="device 'cuda' is not available on this machine"):
        PursuitTorchRLEnv("cooperative", 2, device="cuda")


def test_non_finite_actions_are_refused_and_leave_the_episodes_unchanged():
    env = PursuitTorchRLEnv("cooperative", 2, seed=0)
    td = env.reset()
    before = env.world.chasers.copy()
    td.set((GROUP, "action"), torch.full((2, 3, env.world.action_dim), float("nan")))
    with pytest.raises(ValueError, match="finite"):
        env.step(td)
    assert np.array_equal(env.world.chasers, before)


def test_the_package_imports_without_torchrl_and_the_module_names_the_extra():
    code = ("import sys; import uav_pursuit_env; assert 'torchrl' not in sys.modules, 'torchrl imported'; "
            "sys.modules['torchrl'] = None\n"
            "try:\n    import uav_pursuit_env.envs.torchrl\nexcept ImportError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "pip install 'uav-pursuit-env[torchrl]'" in out.stdout


# ---------------------------------------------------------------------------------------------
# TorchRL's wrappers around the PettingZoo and Gymnasium envs
# ---------------------------------------------------------------------------------------------
def pettingzoo_wrapper() -> PettingZooWrapper:
    return PettingZooWrapper(uav_pursuit_env.parallel_env("cooperative"), return_state=True,
                             group_map={GROUP: agent_names(3)})


def test_check_env_specs_on_the_pettingzoo_wrapper():
    check_env_specs(pettingzoo_wrapper(), seed=0)


def test_the_pettingzoo_wrapper_hands_out_float32_observations():
    env = pettingzoo_wrapper()
    assert env.observation_spec[GROUP, "observation"].dtype == torch.float32
    assert env.rollout(2)["next", GROUP, "observation"].dtype == torch.float32


def test_the_pettingzoo_wrapper_carries_the_step_diagnostics():
    env = pettingzoo_wrapper()
    assert (GROUP, "info", "distance_to_slot") in env.observation_spec.keys(True, True)
    check_env_specs(env, seed=0)
    assert (GROUP, "info", "distance_to_slot") in env.rollout(2).keys(True, True)


def test_check_env_specs_on_gymenv():
    env = GymEnv(uav_pursuit_env.GYM_ID)
    check_env_specs(env, seed=0)


def test_check_env_specs_on_the_gym_wrapper():
    check_env_specs(GymWrapper(gymnasium.make(uav_pursuit_env.GYM_ID)), seed=0)


@pytest.mark.xfail(strict=True, reason="Python-scalar info values: TorchRL's default info reader reads "
                                       "value.dtype, which a Python float or bool lacks")
def test_the_gym_wrapper_reads_the_infos_without_a_transform():
    env = GymWrapper(gymnasium.make(uav_pursuit_env.GYM_ID))
    registered = env.auto_register_info_dict()
    assert registered is env  # no TensorDictPrimer was needed
    assert "distance_to_slot" in env.rollout(2)["next"].keys()


# ---------------------------------------------------------------------------------------------
# MAPPO / IPPO
# ---------------------------------------------------------------------------------------------
TINY = {"obs_mode": "truth", "max_steps": 50}
TINY_HP = {"rollout_steps": 64, "minibatch_frames": 64, "epochs": 2}


def tiny_run(algo, logdir, **kwargs):
    from baselines.learners import torchrl as torchrl_learner

    args = {"overrides": TINY, "timesteps": 3000, "n_envs": 4, "seed": 0, "logdir": logdir,
            "hyperparameters": TINY_HP, "progress": False, "val_episodes": 2, **kwargs}
    return torchrl_learner.train(algo, "cooperative", **args)


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    return {algo: tiny_run(algo, tmp_path_factory.mktemp(algo)) for algo in ("mappo", "ippo")}


@pytest.mark.parametrize("algo, other", [("mappo", "ippo"), ("ippo", "mappo")])
def test_a_tiny_run_trains_saves_reloads_and_is_refused_as_the_other_algorithm(tiny_runs, algo, other):
    from baselines import rundir
    from baselines.episodes import TEST_SEED, evaluate
    from baselines.learners import torchrl as torchrl_learner

    result = tiny_runs[algo]
    final = Path(result["checkpoint"])
    logdir = final.parent
    assert result["timesteps"] >= 3000 and final.is_file() and (logdir / "best_model.pt").is_file()
    assert len(list((logdir / "checkpoints").glob("model_*_steps.pt"))) == rundir.CHECKPOINTS
    assert list((logdir / "tb").rglob("events.out.tfevents.*")) and (logdir / "evaluations.json").is_file()
    _, config = torchrl_learner.read_checkpoint(final)
    assert config.algo == algo and config.overrides == TINY and config.hyperparameters["rollout_steps"] == 64
    assert config.layout["observation_dim"] == uav_pursuit_env.parallel_env("cooperative", **TINY).layout.size
    assert len(config.obs_norm["features"]["mean"]) == torchrl_learner.EgocentricFeatures(config).size
    assert config.obs_norm["state"] is None  # MAPPO's default critic reads the team's features, not the env's state
    assert config.hyperparameters.get("critic_input") == ("team" if algo == "mappo" else None)
    loaded = torchrl_learner.load_policy(final, algo=algo, scenario=config.make_scenario())
    obs = PursuitWorld(config.make_scenario(), 5).reset()
    assert np.array_equal(loaded.act_batch(obs), result["policy"].act_batch(obs))
    table = evaluate(loaded, "cooperative", 2, TEST_SEED, **TINY).summary()
    assert table == evaluate(result["policy"], "cooperative", 2, TEST_SEED, **TINY).summary()
    with pytest.raises(ValueError, match=f"is a {algo} checkpoint, not {other}"):
        torchrl_learner.load_policy(final, algo=other)
    with pytest.raises(ValueError, match="another observation layout"):
        torchrl_learner.load_policy(final, scenario=make_scenario("cooperative", obs_mode="estimate"))


def test_mappo_on_the_env_state_trains_with_it_and_restores_its_critic(tmp_path):
    from baselines.learners import torchrl as torchrl_learner

    result = tiny_run("mappo", tmp_path / "state", hyperparameters={**TINY_HP, "critic_input": "state"})
    payload, config = torchrl_learner.read_checkpoint(result["checkpoint"])
    assert config.hyperparameters["critic_input"] == "state" and config.obs_norm["state"] is not None
    env = torchrl_learner.make_env(config, 2, seed=0)
    assert "state" in env.observation_spec.keys()
    modules = torchrl_learner.restore_modules(payload, config)
    assert isinstance(modules.critic_net, torchrl_learner.StateCritic)
    values = modules.critic(env.reset()).get(("chasers", "state_value"))
    assert values.shape == (2, 3, 1) and torch.isfinite(values).all()
    default = torchrl_learner.make_config("mappo", overrides=TINY)
    assert "state" not in torchrl_learner.make_env(default, 2, seed=0).observation_spec.keys()
    with pytest.raises(ValueError, match="critic_input"):
        torchrl_learner.check_hyperparameters("mappo", {"critic_input": "truth"})
    with pytest.raises(ValueError, match="unknown hyperparameter"):
        torchrl_learner.check_hyperparameters("ippo", {"critic_input": "team"})


def test_the_same_seed_trains_the_same_policy(tiny_runs, tmp_path):
    again = tiny_run("ippo", tmp_path / "again")
    obs = PursuitWorld(make_scenario("cooperative", **TINY), 5).reset()
    assert np.array_equal(again["policy"].act_batch(obs), tiny_runs["ippo"]["policy"].act_batch(obs))
    assert again["history"]["return"] == tiny_runs["ippo"]["history"]["return"]


@pytest.mark.parametrize("kwargs, error, message", [
    ({"algo": "sac"}, ValueError, "algo must be one of"),
    ({"device": "nonsense"}, ValueError, "device 'nonsense' is not a torch device"),
    ({"hyperparameters": {"learning_rate": 1e-3}}, ValueError, "unknown hyperparameter"),
    ({"hyperparameters": {"lr": -1.0}}, ValueError, "hyperparameter lr must be in"),
    ({"hyperparameters": {"epochs": 0}}, ValueError, "hyperparameter epochs must be in"),
    ({"hyperparameters": {"minibatch_frames": 10_000}}, ValueError, "exceeds the frames of one iteration"),
    ({"overrides": {"collision_radius": 2.0}}, ValueError, "overrides may only set"),
    ({"timesteps": 0}, ValueError, "timesteps must be a positive integer"),
    ({"scenario": "nowhere"}, ValueError, "scenario must be one of"),
])
def test_bad_arguments_fail_before_training(tmp_path, kwargs, error, message):
    from baselines.learners import torchrl as torchrl_learner

    args = {"algo": "mappo", "scenario": "cooperative", "logdir": tmp_path / "run", "progress": False, **kwargs}
    with pytest.raises(error, match=message):
        torchrl_learner.train(**args)
    assert not (tmp_path / "run").exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_an_unavailable_device_fails_before_training(tmp_path):
    from baselines.learners import torchrl as torchrl_learner

    with pytest.raises(ValueError, match="device 'cuda' is not available"):
        torchrl_learner.train("ippo", device="cuda", logdir=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_checkpoint_of_another_algorithm_or_kind_is_refused_before_training(tiny_runs, tmp_path):
    from baselines.learners import torchrl as torchrl_learner

    mappo = tiny_runs["mappo"]["checkpoint"]
    with pytest.raises(ValueError, match="is a mappo checkpoint, not ippo"):
        torchrl_learner.train("ippo", overrides=TINY, resume=mappo, logdir=tmp_path / "run", progress=False)
    with pytest.raises(ValueError, match=r"does not fit the networks of these hyperparameters \(net_arch \[32\]"):
        torchrl_learner.train("mappo", overrides=TINY, resume=mappo, logdir=tmp_path / "run", progress=False,
                            hyperparameters={"net_arch": [32]})
    assert not (tmp_path / "run").exists()
    sb3_like = tmp_path / "model.zip"
    sb3_like.write_bytes(b"PK\x05\x06" + bytes(18))  # an empty zip archive
    with pytest.raises(ValueError, match="not a TorchRL MAPPO/IPPO checkpoint"):
        torchrl_learner.load_policy(sb3_like)


def test_mappo_refuses_an_env_without_a_state():
    from baselines.learners import torchrl as torchrl_learner

    env = PursuitTorchRLEnv("cooperative", 2, state=False)
    with pytest.raises(ValueError, match="needs the env's global state"):
        torchrl_learner.check_state_available("mappo", env)
    torchrl_learner.check_state_available("ippo", env)


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_the_rollout_memory_estimate_is_about_what_a_collected_batch_takes(algo, tmp_path):
    from baselines.learners import torchrl as torchrl_learner

    run = torchrl_learner.resolve(algo, "cooperative", TINY, timesteps=96, n_envs=2, logdir=tmp_path,
                                  hyperparameters={"rollout_steps": 16, "minibatch_frames": 16})
    parts = torchrl_learner._setup(run)
    batch = next(iter(parts.collector))
    parts.collector.shutdown()
    # the estimate counts the batch three times over: itself, the replay buffer's copy, the update's
    assert torchrl_learner.rollout_bytes(run.config, 2) / 3 == pytest.approx(batch.bytes(), rel=0.05)


def test_running_norm_merges_batches_into_the_overall_statistics():
    from baselines.learners.torchrl import RunningNorm

    x = torch.randn(1000, 4, dtype=torch.float64) * torch.tensor([1.0, 2.0, 3.0, 4.0]) + 5.0
    norm = RunningNorm(4)
    for chunk in x.split(137):
        norm.update(chunk)
    assert torch.allclose(norm.mean, x.mean(0), atol=1e-6)
    assert torch.allclose(norm.var, x.var(0, unbiased=False), rtol=1e-4)


# ---------------------------------------------------------------------------------------------
# train.py --algo mappo / ippo
# ---------------------------------------------------------------------------------------------
#: train.py options of a tiny TorchRL run: whole iterations of 4 episodes x 64 steps x 3 chasers = 768.
TRAIN_PY = ["--n-envs", "4", "--obs-mode", "truth", "--max-steps", "50", "--hp", "rollout_steps=64",
            "--hp", "minibatch_frames=64", "--hp", "epochs=2", "--val-episodes", "2", "--eval-episodes", "2",
            "--no-progress-bar"]


@pytest.fixture(scope="module")
def train_py_runs(tmp_path_factory):
    import train

    runs = {}
    for algo in ("mappo", "ippo"):
        logdir = tmp_path_factory.mktemp(f"train-{algo}") / "run"
        runs[algo] = logdir, train.main(["--algo", algo, "--timesteps", "3000", "--logdir", str(logdir), *TRAIN_PY])
    return runs


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_train_py_trains_mappo_and_ippo_into_a_run_directory(train_py_runs, algo, capsys):
    import json

    from baselines import rundir
    from baselines.evaluate import main as evaluate_main
    from baselines.learners import torchrl as torchrl_learner

    logdir, results = train_py_runs[algo]
    manifest = json.loads((logdir / "run.json").read_text())
    assert manifest["status"] == "completed" and manifest["backend"] == "torchrl"
    assert manifest["config"]["algo"] == algo and manifest["versions"]["torchrl"] == torchrl.__version__
    # 3000 requested, trained in whole iterations of 768: 4 of them
    assert manifest["timesteps"] == {"requested": 3000, "target": 3072, "done": 3072} == {
        **manifest["timesteps"], "done": results["timesteps"]}
    for name in ("final_model.pt", "best_model.pt", "evaluations.json", "learning_curve.png", "results.json",
                 "results.md"):
        assert (logdir / name).is_file(), name
    assert len(list((logdir / "checkpoints").glob("model_*_steps.pt"))) == rundir.CHECKPOINTS
    written = [logdir / "final_model.pt", logdir / "best_model.pt", *(logdir / "checkpoints").glob("*.pt")]
    assert {name: record["sha256"] for name, record in manifest["models"].items()} == {
        str(path.relative_to(logdir)): rundir.sha256(path) for path in written}  # every model file, with its hash
    assert list((logdir / "tb").rglob("events.out.tfevents.*"))
    recorded = {p["name"]: p["summary"] for p in json.loads((logdir / "results.json").read_text())["policies"]}
    assert list(recorded) == ["random", "scripted", algo.upper()] and "return_gap_fraction" in results
    _, config = torchrl_learner.read_checkpoint(logdir / "final_model.pt", algo)
    assert config.overrides == TINY and config.train["timesteps"] == 3072
    # the evaluate CLI loads the .pt with the env settings it was trained with and flies the same
    # held-out episodes as the run's own final evaluation
    table = evaluate_main(["--policy", str(logdir / "final_model.pt"), "--episodes", "2"])[0].summary()
    assert table["return"][0] == pytest.approx(recorded[algo.upper()]["return"]["mean"], rel=1e-9)
    assert "obs_mode 'truth'" in capsys.readouterr().out


def test_train_py_starts_a_new_run_from_a_saved_checkpoint(train_py_runs, tmp_path):
    import json

    import train

    source = train_py_runs["ippo"][0] / "final_model.pt"
    logdir = tmp_path / "more"
    results = train.main(["--algo", "ippo", "--resume", str(source), "--timesteps", "768", "--logdir", str(logdir),
                          *TRAIN_PY])
    manifest = json.loads((logdir / "run.json").read_text())
    assert manifest["timesteps"] == {"requested": 768, "target": 3072 + 768, "done": 3072 + 768}
    assert results["timesteps"] == 3072 + 768 and manifest["config"]["train"]["resume"] == str(source)


def sb3_like_model(path: Path) -> Path:
    """A zip holding an SB3 model's config entry (a ppo model as far as train.py's checks read it)."""
    import zipfile

    from baselines.learners import sb3

    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr(sb3.CONFIG_ENTRY, sb3.make_config("ppo", "cooperative", TINY).to_json())
    return path


def bad_train_py_cases(runs, tmp_path):
    ippo = str(runs["ippo"][0] / "final_model.pt")
    return [
        (["--hp", "lr=-1"], "--hp: hyperparameter lr must be in (0, 1], got -1"),
        (["--hp", "n_steps=64"], "--hp: unknown hyperparameter(s) ['n_steps']"),
        (["--hp", "minibatch_frames=100000"], "exceeds the frames of one iteration"),
        (["--scenario", "dogfight"], "--scenario must be one of"),
        (["--device", "nonsense"], "--device 'nonsense' is not a torch device"),
        (["--resume", ippo], f"--resume {ippo!r} is a TorchRL checkpoint (.pt) of ippo, but --algo is 'mappo'"),
        (["--resume", str(sb3_like_model(tmp_path / "ppo.zip"))],
         "is a Stable-Baselines3 model (.zip) of ppo, but --algo is 'mappo'"),
        (["--resume", str(tmp_path / "missing.pt")], "does not exist"),
        (["--residual"], "--residual does not apply to --algo mappo"),
        (["--shaping", "none", "--eval-freq", "768"], "--shaping, --eval-freq do not apply to --algo mappo"),
        (["--timesteps", "2e10"], "--timesteps must be at most"),
    ] + ([] if torch.cuda.is_available() else [(["--device", "cuda"], "CUDA is not available on this machine")])


def test_train_py_checks_every_mappo_argument_before_the_logdir_exists(train_py_runs, tmp_path, capsys):
    import train

    cases = bad_train_py_cases(train_py_runs, tmp_path)
    for args, message in cases:
        with pytest.raises(SystemExit) as exc:
            # the case's options last, so that they override TRAIN_PY's; a case that was not refused trains one iteration
            train.main(["--algo", "mappo", "--logdir", str(tmp_path / "run"), *TRAIN_PY, "--timesteps", "768", *args])
        assert exc.value.code == 2, args
        assert message in capsys.readouterr().err, (args, message)
        assert not (tmp_path / "run").exists(), args
    # a run directory in use is refused, and a TorchRL run does not continue in place
    mappo_run = train_py_runs["mappo"][0]
    for args, message in ((["--algo", "mappo", *TRAIN_PY], "already holds a run (completed"),
                          (["--resume"], "is a torchrl run; only SB3 runs continue in place")):
        with pytest.raises(SystemExit):
            train.main([*args, "--logdir", str(mappo_run)])
        assert message in capsys.readouterr().err
    # and an SB3 run is refused a TorchRL checkpoint, naming both
    with pytest.raises(SystemExit):
        train.main(["--algo", "ppo", "--resume", str(train_py_runs["mappo"][0] / "final_model.pt"),
                    "--logdir", str(tmp_path / "run")])
    assert "is a TorchRL checkpoint (.pt) of mappo, but --algo is 'ppo'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_ctrl_c_stops_a_mappo_run_after_the_iteration_and_saves_it(tmp_path):
    import json
    import os
    import signal
    import time

    from baselines import rundir
    from baselines.learners import torchrl as torchrl_learner

    logdir = tmp_path / "run"
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "--algo", "mappo", "--timesteps", "76800",
                                "--logdir", str(logdir), *TRAIN_PY], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list((logdir / "checkpoints").glob("model_*_steps.pt")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no checkpoint"
        time.sleep(0.01)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == rundir.INTERRUPTED_EXIT, err
    assert "Traceback" not in err and "Ctrl-C" in err
    manifest = json.loads((logdir / "run.json").read_text())
    done = manifest["timesteps"]["done"]
    assert manifest["status"] == "interrupted" and 768 <= done < 76800 and done % 768 == 0
    payload, _ = torchrl_learner.read_checkpoint(logdir / "final_model.pt", "mappo")
    assert payload["timesteps"] == done  # whole iterations: what the networks were trained on
    assert f"--resume {logdir / 'final_model.pt'} --logdir NEW_DIR --timesteps {76800 - done}" in out
    assert (logdir / "learning_curve.png").is_file() and not (logdir / "results.json").exists()


#: ``python -c WITHOUT_SB3 MODULE ARGS`` runs ``python -m MODULE ARGS`` where Stable-Baselines3 cannot be imported.
WITHOUT_SB3 = """
import runpy, sys

sys.modules["stable_baselines3"] = None  # as if not installed: importing it fails, importlib.util.find_spec finds none
module, sys.argv = sys.argv[1], sys.argv[1:]
runpy.run_module(module, run_name="__main__")
imported = sorted(m for m, v in sys.modules.items() if v is not None and m.startswith(("stable_baselines3",
                                                                                      "baselines.learners.sb3")))
assert not imported, imported
"""


def test_mappo_trains_and_evaluates_without_stable_baselines3(tmp_path):
    import json
    import os

    logdir = tmp_path / "run"
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", WITHOUT_SB3, "train", "--algo", "mappo", "--timesteps", "768",
                          "--logdir", str(logdir), *TRAIN_PY], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr
    assert json.loads((logdir / "run.json").read_text())["status"] == "completed"
    assert (logdir / "final_model.pt").is_file() and (logdir / "results.md").is_file()
    out = subprocess.run([sys.executable, "-c", WITHOUT_SB3, "baselines.evaluate", "--policy", str(logdir / "final_model.pt"),
                          "--episodes", "1"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and "| MAPPO |" in out.stdout, out.stderr
