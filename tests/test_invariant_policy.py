"""A policy for any team size: the network over the neighbour slots (``features="sets"``), its
pooled normalisation, and a model trained at one team size flying another."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # baselines/ lives at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

from uav_pursuit_env.scenarios import make_scenario  # noqa: E402

torch = pytest.importorskip("torch")


def test_the_neighbour_set_ignores_the_order_and_the_empty_slots():
    from baselines.networks import NeighbourSet

    torch.manual_seed(0)
    net = NeighbourSet(head=5, slots=4, width=6)
    x = torch.randn(8, 5 + 4 * 6)
    groups = x[:, 5:].reshape(8, 4, 6)
    groups[:, :, 0] = torch.tensor([1.0, 1.0, 1.0, 0.0])  # 3 filled, 1 empty
    out = net(x)
    permuted = torch.cat((x[:, :5], groups[:, [2, 0, 3, 1]].reshape(8, -1)), dim=1)
    torch.testing.assert_close(net(permuted), out)
    scrambled = groups.clone()
    scrambled[:, 3, 1:] = torch.randn(8, 5)  # what an empty slot holds does not matter
    torch.testing.assert_close(net(torch.cat((x[:, :5], scrambled.reshape(8, -1)), dim=1)), out)
    wide = NeighbourSet(head=5, slots=6, width=6)
    wide.load_state_dict(net.state_dict())
    padded = torch.cat((x, torch.zeros(8, 2 * 6)), dim=1)  # two more empty slots
    torch.testing.assert_close(wide(padded)[:, :-1], out[:, :-1])  # only the filled fraction changes
    none = torch.cat((x[:, :5], torch.zeros(8, 4 * 6)), dim=1)
    assert torch.all(net(none)[:, 5:] == 0)


def test_pooled_statistics_are_the_statistics_of_every_slot_together():
    from baselines.features import SlotSets
    from baselines.learners.sb3 import PooledSlotStatistics

    sets = SlotSets(head=2, slots=3, width=4)
    rng = np.random.default_rng(0)
    rms = PooledSlotStatistics((2 + 12,), sets)
    batches = [rng.normal(rng.normal(size=14), rng.uniform(0.5, 3, 14), (50, 14)) for _ in range(4)]
    for batch in batches:
        rms.update(batch)
    data = np.concatenate(batches)
    pooled = data[:, 2:].reshape(-1, 3, 4).reshape(-1, 4)  # every slot's samples together
    for k in range(3):
        np.testing.assert_allclose(rms.mean[2 + 4 * k + 1 : 2 + 4 * k + 4], pooled[:, 1:].mean(axis=0), rtol=1e-3)
        np.testing.assert_allclose(rms.var[2 + 4 * k + 1 : 2 + 4 * k + 4], pooled[:, 1:].var(axis=0), rtol=2e-3)
        assert rms.mean[2 + 4 * k] == 0.0 and rms.var[2 + 4 * k] == 1.0  # the link bit passes as it is
    np.testing.assert_allclose(rms.mean[:2], data[:, :2].mean(axis=0), rtol=1e-3)


def test_a_sets_policy_trained_at_three_flies_five_and_a_plain_one_is_refused(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.episodes import evaluate
    from baselines.features import SlotSets
    from baselines.learners import sb3

    overrides = {"obs_mode": "truth", "max_steps": 40}
    hp = {"n_steps": 32, "batch_size": 96, "n_epochs": 1}
    for features in ("sets", "egocentric"):
        config = sb3.make_config("ppo", "swarm", overrides, hp, features=features)
        sets = SlotSets.of(config.observation_layout) if features == "sets" else None
        venv = sb3.normalize(sb3.make_vec_env("swarm", 2, 0, features=features, **overrides), 0.99, sets=sets)
        model = sb3.build_model("ppo", venv, hp, seed=0, sets=sets)
        model.learn(200)
        path = sb3.save_policy(model, tmp_path / f"{features}.zip", config)
        five = make_scenario("swarm", n_chasers=5, **overrides)
        policy = sb3.load_policy(path, five)  # the bounded layout fits any team size, either network
        result = evaluate(policy, "swarm", 2, 0, n_chasers=5, **overrides).summary()
        assert np.isfinite(result["return"][0])
    plain = sb3.make_config("ppo", "cooperative", overrides, hp)
    venv = sb3.normalize(sb3.make_vec_env("cooperative", 2, 0, **overrides), 0.99)
    model = sb3.build_model("ppo", venv, hp, seed=0)
    path = sb3.save_policy(model, tmp_path / "plain.zip", plain)
    with pytest.raises(ValueError, match="another observation layout"):
        sb3.load_policy(path, make_scenario("cooperative", n_chasers=5, **overrides))


def test_a_target_policy_cannot_take_set_features():
    pytest.importorskip("stable_baselines3")
    from baselines.learners import sb3

    with pytest.raises(ValueError, match="features 'sets' reads the chasers' neighbour slots"):
        sb3.make_config("ppo", "pursuit_evasion", {}, {}, features="sets", team="target")


def test_sets_need_neighbour_slots_and_other_team_sizes_need_a_per_chaser_policy():
    pytest.importorskip("stable_baselines3")
    from baselines.learners import sb3
    from baselines.policy_config import check_layout

    with pytest.raises(ValueError, match="a scenario without neighbour slots \\('pursuit' has 1 chaser"):
        sb3.make_config("ppo", "pursuit", {}, {}, features="sets")
    config = sb3.make_config("ppo", "swarm", {"obs_mode": "truth"}, {}, features="sets")
    five = make_scenario("swarm", obs_mode="truth", n_chasers=5)
    check_layout(config, five, any_team_size=True)  # SB3's policies act on each chaser's observation alone
    with pytest.raises(ValueError, match="n_chasers: 3 vs 5.*--n-chasers 3"):  # a learner whose networks are sized by N
        check_layout(config, five)
    with pytest.raises(ValueError, match="neighbor_slots: 4 vs None"):  # bounded against per-chaser: the env's N shown
        check_layout(config, make_scenario("cooperative", obs_mode="truth", n_chasers=3), any_team_size=True)
