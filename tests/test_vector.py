"""PerchVectorEnv: the same episodes as N single envs, Gymnasium's vector API, bad input."""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
import pytest

import perch_gym
from perch_gym.control import ACTION_TYPES
from perch_gym.envs.task import REWARD_TERMS
from perch_gym.envs.vector import PerchVectorEnv
from tests.helpers import CEILING, WALL

N = 8


def make_vec(env_id=CEILING, n=N, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def assert_info_equal(single: dict, batched: dict, i: int, where: str):
    for key, value in single.items():
        np.testing.assert_allclose(
            np.asarray(batched[key][i], dtype=float),
            np.asarray(value, dtype=float),
            atol=1e-9,
            err_msg=f"{where}: {key}",
        )


@pytest.mark.parametrize("randomize", [False, True])
@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_same_episodes_as_single_envs(action_type, randomize, make_env):
    kwargs = dict(action_type=action_type, randomize=randomize, max_episode_seconds=0.4)
    if randomize:
        kwargs["vehicle"] = {"pad_adhesion_n": 3.0}
    env_id = "perch_gym/Perch-v0"
    vec = make_vec(env_id, **kwargs)
    singles = [make_env(env_id, **kwargs) for _ in range(N)]
    obs, info = vec.reset(seed=11)
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(seed=11 + i)
        np.testing.assert_allclose(obs[i], single_obs, atol=1e-9)
        assert_info_equal(single_info, info, i, "reset")
    rng = np.random.default_rng(0)
    base = np.array([0.45, 0.0, 0.0, 0.0]) if action_type != "motors" else np.full(4, 0.45)
    resets = 0
    for step in range(100):  # 40-step episodes: two resets each, some crashes
        actions = (base + rng.normal(0.0, 0.35, (N, 4))).astype(np.float32)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(actions[i])
            where = f"step {step} vehicle {i}"
            assert (te, tr) == (terminated[i], truncated[i]), where
            assert r == pytest.approx(rewards[i], abs=1e-9), where
            if te or tr:
                resets += 1
                np.testing.assert_allclose(info["final_obs"][i], o, atol=1e-9, err_msg=where)
                assert_info_equal(inf, info["final_info"], i, where)
                o, inf = env.reset()
            np.testing.assert_allclose(obs[i], o, atol=1e-9, err_msg=where)
            assert_info_equal(inf, info, i, where)
    assert resets >= 2 * N


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_one_thread_and_two_step_the_same_episodes():
    """The serial loop (one thread) and the parallel one (two) give the same bits, parked vehicles too."""
    kwargs = dict(randomize=True, max_episode_seconds=0.4)
    vecs = [PerchVectorEnv(num_envs=6, num_threads=threads, **kwargs) for threads in (1, 2)]
    first = [vec.reset(seed=5)[0] for vec in vecs]
    np.testing.assert_array_equal(first[0], first[1])
    rng = np.random.default_rng(3)
    for step in range(90):  # 40-step episodes: autoresets on both
        if step == 30:
            for vec in vecs:
                vec.park(2)
        actions = (np.array([0.45, 0.0, 0.0, 0.0]) + rng.normal(0.0, 0.3, (6, 4))).astype(np.float32)
        (obs_a, r_a, te_a, tr_a, _), (obs_b, r_b, te_b, tr_b, _) = (vec.step(actions) for vec in vecs)
        np.testing.assert_array_equal(obs_a, obs_b, err_msg=f"step {step}")
        np.testing.assert_array_equal(r_a, r_b, err_msg=f"step {step}")
        assert te_a.tolist() == te_b.tolist() and tr_a.tolist() == tr_b.tolist(), f"step {step}"


def test_both_envs_report_the_info_contracts_keys_in_its_order(make_env):
    from perch_gym.envs.info import INFO_KEYS

    expected = [*INFO_KEYS, *(f"reward_{name}" for name in REWARD_TERMS)]
    env = make_env(CEILING)
    assert list(env.reset(seed=0)[1]) == expected
    assert list(env.step(np.zeros(4, dtype=np.float32))[4]) == expected
    vec = PerchVectorEnv(num_envs=2)
    vec.reset(seed=0)
    info = vec.step(np.zeros((2, 4), dtype=np.float32))[4]
    assert [k for k in info if not k.startswith("_") and not k.startswith("final")] == expected


def test_vector_api_and_spaces(make_env):
    vec = make_vec(n=4, action_type="attitude")
    assert isinstance(vec.unwrapped, PerchVectorEnv) and isinstance(vec, gym.vector.VectorEnv)
    assert vec.num_envs == 4 and vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    assert vec.observation_space.shape == (4, 32) and vec.action_space.shape == (4, 4)
    assert vec.single_observation_space == make_env(CEILING).observation_space
    obs, info = vec.reset(seed=0)
    assert obs.dtype == np.float32 and vec.observation_space.contains(obs)
    assert all(isinstance(v, np.ndarray) and v.shape[0] == 4 for v in info.values())
    obs, rewards, terminated, truncated, info = vec.step(vec.action_space.sample())
    assert rewards.dtype == np.float64 and terminated.dtype == bool and truncated.dtype == bool
    assert vec.observation_space.contains(obs)
    assert np.allclose(rewards, sum(info[f"reward_{t}"] for t in REWARD_TERMS), atol=1e-9)
    vec.close()
    vec.close()  # twice is fine
    assert perch_gym.PerchVectorEnv is PerchVectorEnv


def test_autoreset_same_step_after_a_crash():
    vec = make_vec(n=3, action_type="attitude", reset_noise_scale=0.0)  # all three fall alike
    vec.reset(seed=0)
    fall = np.tile([-1.0, 0.0, 0.0, 0.0], (3, 1)).astype(np.float32)
    for _ in range(200):
        obs, rewards, terminated, truncated, info = vec.step(fall)
        if terminated.any():
            break
    assert terminated.all() and "final_obs" in info and info["_final_obs"].all()
    assert info["final_info"]["crashed"].all() and not info["crashed"].any()  # info is the new episode's
    assert np.all(info["time_s"] == 0.0)
    assert not np.array_equal(info["final_obs"][0], obs[0])


def test_nan_actions_raise_and_bad_arguments_are_named():
    vec = make_vec(n=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"vehicles \[1\]"):
        vec.step(np.array([[0.4, 0, 0, 0], [np.nan, 0, 0, 0]], dtype=np.float32))
    with pytest.raises(ValueError, match="actions must have shape"):
        vec.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="num_envs"):
        PerchVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="num_threads"):
        PerchVectorEnv(num_envs=2, num_threads=999)
    with pytest.raises(ValueError, match="start_distance"):
        make_vec(n=2, start_distance=-1)


def test_a_diverging_vehicle_ends_alone():
    vec = make_vec(n=3, action_type="attitude")
    vec.reset(seed=0)
    vec.unwrapped.envs[1].sim.data.qvel[:] = 1e9
    hover = np.tile([0.41, 0.0, 0.0, 0.0], (3, 1)).astype(np.float32)
    obs, rewards, terminated, truncated, info = vec.step(hover)
    assert terminated.tolist() == [False, True, False]
    assert info["final_info"]["physics_error"][1] and not info["physics_error"][[0, 2]].any()
    assert np.all(np.isfinite(obs)) and rewards[1] < 0
    for _ in range(20):
        obs, rewards, terminated, *_ = vec.step(hover)
        assert not terminated.any()


def test_turbulent_wind_same_as_single_envs(make_env):
    """Each vehicle plays its own Dryden series, across blocks of values and autoresets, as a single env."""
    n = 3
    kwargs = dict(wind_speed=5.0, turbulence="dryden", turbulence_length_m=3.0, max_episode_seconds=6.0)
    vec = make_vec(n=n, num_threads=1, **kwargs)  # one thread: the other core may be busy
    singles = [make_env(CEILING, **kwargs) for _ in range(n)]
    obs, info = vec.reset(seed=21)
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(seed=21 + i)
        assert_info_equal(single_info, info, i, "reset")
    rng = np.random.default_rng(1)
    resets = 0
    for step in range(1300):  # 600-step episodes: a second block of values (512) in each, and resets
        actions = (np.array([0.4, 0.0, 0.0, 0.0]) + rng.normal(0.0, 0.05, (n, 4))).astype(np.float32)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(actions[i])
            where = f"step {step} vehicle {i}"
            if te or tr:
                resets += 1
                assert_info_equal(inf, info["final_info"], i, where)
                o, inf = env.reset()
                assert_info_equal(inf, info, i, where)
            # Cheap checks every step (the full info every 100 steps and at every reset).
            assert (te, tr) == (terminated[i], truncated[i]) and abs(r - rewards[i]) <= 1e-9, where
            assert np.array_equal(inf["wind_m_s"], info["wind_m_s"][i]), where
            assert np.allclose(obs[i], o, rtol=0.0, atol=1e-9), where
            if step % 100 == 0:
                assert_info_equal(inf, info, i, where)
    assert resets >= n
    assert np.ptp(info["wind_m_s"][:, 0]) > 0.0  # the vehicles' winds differ


def test_one_incline_per_vehicle_is_the_single_env_at_that_incline(make_env):
    vec = PerchVectorEnv(2, inclines_deg=[0.0, 135.0], randomize=True)
    singles = [make_env("perch_gym/Perch-v0", incline_deg=a, randomize=True) for a in (0.0, 135.0)]
    obs, info = vec.reset(seed=[4, 5])
    np.testing.assert_allclose(info["incline_deg"], [0.0, 135.0], atol=1e-12)
    actions = np.tile(np.array([0.45, 0.1, -0.1, 0.0], dtype=np.float32), (2, 1))
    for _ in range(20):
        obs, *_ = vec.step(actions)
    for i, env in enumerate(singles):
        env.reset(seed=4 + i)
        for _ in range(20):
            single_obs, *_ = env.step(actions[i])
        np.testing.assert_allclose(obs[i], single_obs, atol=1e-9)
    with pytest.raises(ValueError, match="inclines_deg must hold 2"):
        PerchVectorEnv(2, inclines_deg=[0.0])


def test_a_parked_vehicle_stands_still_and_the_others_fly_as_before():
    vec, alone = PerchVectorEnv(2, randomize=True), PerchVectorEnv(1, randomize=True)
    vec.reset(seed=[7, 8])
    alone.reset(seed=[8])
    vec.park(0)
    held = vec.envs[0].sim.data.qpos.copy()
    actions = np.zeros((2, 4), dtype=np.float32)  # no thrust: the flying one falls and crashes
    crashes = 0
    for _ in range(300):
        obs, _, terminated, truncated, _ = vec.step(actions)
        single_obs, _, single_end, single_cut, _ = alone.step(actions[1:])
        assert not (terminated[0] or truncated[0])  # a parked vehicle never ends nor resets
        np.testing.assert_array_equal(obs[1], single_obs[0])
        assert (terminated[1], truncated[1]) == (single_end[0], single_cut[0])
        crashes += int(single_end[0])
    assert crashes >= 1  # the other one crashed and was reset meanwhile
    np.testing.assert_array_equal(vec.envs[0].sim.data.qpos, held)
    vec.reset(seed=[7, 8])  # a reset takes the parked vehicle back
    start = vec.envs[0].sim.data.qpos.copy()
    vec.step(actions)
    assert not np.array_equal(vec.envs[0].sim.data.qpos, start)
    with pytest.raises(ValueError, match="vehicle must be in"):
        vec.park(2)


def test_a_batched_env_pickles_and_deep_copies_mid_episode_and_steps_on_bit_for_bit():
    import copy
    import pickle

    vec = gym.make_vec(WALL, num_envs=3, vectorization_mode="vector_entry_point", randomize=True,
                       action_type="attitude")  # fmt: skip
    vec.reset(seed=1)
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 3, 4)).astype(np.float32)
    for action in actions[:20]:
        vec.step(action)
    copies = [pickle.loads(pickle.dumps(vec)), copy.deepcopy(vec)]
    for action in actions[20:]:
        obs, reward, terminated, truncated, _ = vec.step(action)
        for other in copies:
            o, r, te, tr, _ = other.step(action)
            np.testing.assert_array_equal(o, obs)
            np.testing.assert_array_equal(r, reward)
            assert np.array_equal(te, terminated) and np.array_equal(tr, truncated)
