"""perch-gym train: each algorithm trains, saves, reloads and predicts; resume; load_policy errors."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402

import perch_gym  # noqa: E402, F401
from perch_gym.policies import POLICY_DIR, load_policy  # noqa: E402
from perch_gym.train.checkpoints import latest_checkpoint  # noqa: E402
from perch_gym.train.cli import build_parser, load_hyperparams, train  # noqa: E402

SMALL = {
    "ppo": ["--timesteps", "1024", "--n-envs", "2"],
    "sac": ["--timesteps", "600", "--n-envs", "2"],
    "td3": ["--timesteps", "600", "--n-envs", "2"],
    "recurrentppo": ["--timesteps", "512", "--n-envs", "2"],
}


def small_hyperparams(tmp_path, algo):
    """The shipped YAML block with sizes a test can afford."""
    block = load_hyperparams(algo, "perch_gym/PerchCeiling-v0")
    block.update(
        {"n_steps": 256, "batch_size": 128}
        if algo in ("ppo", "recurrentppo")
        else {"learning_starts": 100, "batch_size": 64}
    )
    path = tmp_path / f"{algo}.yml"
    import yaml

    path.write_text(yaml.safe_dump({"perch_gym/PerchCeiling-v0": block}))
    return path


def run_args(tmp_path, algo, *extra):
    return build_parser().parse_args(
        [
            "--algo", algo, "--out", str(tmp_path / algo),
            "--hyperparams", str(small_hyperparams(tmp_path, algo)),
            "--checkpoint-every", "256", "--eval-every", "512",
            "--eval-episodes", "2", "--final-episodes", "2",
            *SMALL[algo], *extra,
        ]
    )  # fmt: skip


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """One small PPO run, trained once: (card, folder). The tests that use it only read it."""
    tmp = tmp_path_factory.mktemp("ppo_source")
    return train(run_args(tmp, "ppo")), tmp / "ppo"


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "recurrentppo"])
def test_trains_saves_reloads_and_predicts(tmp_path, algo, request, make_env):
    if algo == "ppo":
        card, out = request.getfixturevalue("ppo_run")
    else:
        card, out = train(run_args(tmp_path, algo)), tmp_path / algo
    assert card["timesteps"] >= int(SMALL[algo][1]) and card["algorithm"] == algo
    saved = json.loads((out / "model.json").read_text())
    assert saved["env_id"] == "perch_gym/PerchCeiling-v0" and saved["evaluation"]["episodes"] == 2
    assert 0.0 <= saved["evaluation"]["success_rate"] <= 1.0 and saved["wall_clock_s"] > 0
    policy = load_policy(out / "model.zip")
    env = make_env("perch_gym/PerchCeiling-v0", action_type="attitude")
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))
    np.testing.assert_array_equal(policy.predict(obs)[0], action)  # deterministic
    assert policy.obs_mean is not None  # the YAML normalises: the statistics came with it
    assert (out / "progress.csv").read_text().startswith("timesteps,wall_clock_s,success_rate")


# Covered by default in tests/test_checkpoints.py (a resumed run's step count, checkpoints and
# statistics, faster with 128-step rollouts); this one resumes the 1024-step run of the YAML.
@pytest.mark.slow
def test_resume_continues_the_step_count(tmp_path):
    first = run_args(tmp_path, "ppo")
    train(first)
    out = tmp_path / "ppo"
    checkpoint = latest_checkpoint(out)
    assert checkpoint.name == "step_1024" and (checkpoint / "model.vecnormalize.npz").is_file()
    run = json.loads((out / "run.json").read_text())
    resumed = build_parser().parse_args(["--out", str(out), "--resume", "--timesteps", "2048"])
    card = train(resumed)
    assert card["timesteps"] == 2048  # 1024 done + 1024 more, not 2048 from zero
    assert card["wall_clock_s"] >= run["wall_clock_s"]
    assert latest_checkpoint(out).name == "step_2048"


def test_load_policy_names_a_missing_or_corrupt_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing_here.zip"):
        load_policy(tmp_path / "nothing_here.zip")
    corrupt = tmp_path / "ppo_broken.zip"
    corrupt.write_bytes(b"this is not a zip")
    with pytest.raises(ValueError, match="ppo_broken.zip"):
        load_policy(corrupt)


def fly_from_seeds(policy, env, seeds) -> tuple[int, float, float]:
    """Fly ``policy`` one episode from each seed.

    Returns:
        (episodes that end in ``is_success``, mean power over the perched steps in W,
        mean free-air hover power of the vehicles flown in W).

    """
    successes, perched_power, hover_power = 0, [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        hover_power.append(info["hover_power_w"])
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            if info["perched"]:
                perched_power.append(info["power_w"])
        successes += bool(info["is_success"])
    return successes, float(np.mean(perched_power)), float(np.mean(hover_power))


def assert_perches_and_saves_power(policy, env):
    """What a shipped card claims, checked in flight: it perches, and perched it draws less than hovering."""
    successes, perched_w, hover_w = fly_from_seeds(policy, env, range(4))
    # Seeded, so the count is fixed: at the cards' 90-96%, 2 or fewer of 4 is a 1-5% event.
    assert successes >= 3
    assert perched_w < hover_w


def test_the_shipped_ceiling_policy_loads_and_perches(make_env):
    policy = load_policy("ppo_PerchCeiling-v0")
    card = policy.card
    assert card["env_id"] == "perch_gym/PerchCeiling-v0"
    assert (POLICY_DIR / "ppo_PerchCeiling-v0.zip").stat().st_size < 5e6
    assert_perches_and_saves_power(policy, make_env("perch_gym/PerchCeiling-v0", **card["env_kwargs"]))


@pytest.mark.parametrize("name", ["dagger_PerchGround-v0", "ppo_PerchGround-v0"])
def test_the_shipped_ground_policies_load_and_perch(name, make_env):
    policy = load_policy(name)
    card = policy.card
    if name.startswith("dagger"):
        assert card["algorithm"] == "dagger" and card["sb3_class"] == "ppo"
    else:  # PPO fine-tuned from the DAgger network: the card names its start
        assert card["algorithm"] == "ppo" and card["init_from"]["policy"] == "dagger_PerchGround-v0"
    assert (POLICY_DIR / f"{name}.zip").stat().st_size < 5e6
    assert_perches_and_saves_power(policy, make_env(card["env_id"], **card["env_kwargs"]))


def test_the_shipped_from_scratch_wall_policy_loads_and_perches(make_env):
    policy = load_policy("ppo-scratch_PerchWall-v0")
    card = policy.card
    # From scratch: nothing from the pipeline or another network, a curriculum of the env's own starts.
    assert card["init_from"] is None and card["demonstrations"] is None
    assert card["curriculum"]["schedule"].endswith("curriculum_reverse.yml")
    assert_perches_and_saves_power(policy, make_env(card["env_id"], **card["env_kwargs"]))


def test_the_shipped_generalist_perches_on_both_sides_of_the_vertical_with_one_network(make_env):
    policy = load_policy("ppo_Perch-v0")
    card = policy.card
    assert card["env_id"] == "perch_gym/Perch-v0" and card["init_from"]["env_id"] == "perch_gym/Perch-v0"
    # The card's selection seeds give 70% at 0 deg and 60% at 135 deg: none of 4 is a 1-3% event.
    for incline in (0.0, 135.0):
        env = make_env(card["env_id"], incline_deg=incline, **card["env_kwargs"])
        successes, perched_w, hover_w = fly_from_seeds(policy, env, range(4))
        assert successes >= 1, incline
        assert perched_w < hover_w, incline


@pytest.mark.slow
def test_rl_zoo3_trains_from_the_shipped_hyperparameter_file(tmp_path):
    """rl-zoo3's own CLI reads train/hyperparams/ppo.yml and trains on a perch_gym id."""
    pytest.importorskip("rl_zoo3")
    import subprocess

    command = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        "perch_gym/PerchCeiling-v0",
        "--gym-packages",
        "perch_gym",
        "--conf-file",
        str(POLICY_DIR.parent / "hyperparams" / "ppo.yml"),
        "--n-timesteps",
        "4096",
        "--eval-freq",
        "-1",
        "-f",
        str(tmp_path / "logs"),
        "--env-kwargs",
        "action_type:'attitude'",
        "randomize:True",
    ]
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=600, env={**os.environ, "MUJOCO_GL": "egl"}
    )
    assert done.returncode == 0, done.stderr[-2000:]
    saved = list(
        (tmp_path / "logs" / "ppo").glob("perch_gym-PerchCeiling-v0_*/perch_gym-PerchCeiling-v0.zip")
    )
    assert len(saved) == 1 and saved[0].stat().st_size > 10_000


def test_curriculum_promotes_on_the_training_success_rate(tmp_path):
    import stable_baselines3 as sb3

    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.train.curriculum import Curriculum, CurriculumCallback

    venv = make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=2, seed=0, num_threads=1)
    from stable_baselines3.common.logger import Logger

    model = sb3.PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))
    stages = (
        {"incline_deg": 0.0, "start_distance": 0.6},
        {"incline_deg": [20.0, 30.0], "start_distance": 0.8},
    )
    curriculum = Curriculum(stages, promote_at=0.5, window=4)
    callback = CurriculumCallback(curriculum, tmp_path / "curriculum.csv", clock=lambda: 0.0)
    callback.init_callback(model)
    callback.on_training_start(locals(), globals())
    assert venv.get_attr("incline_range_deg") == [(0.0, 0.0)] * 2
    assert venv.get_attr("config")[0].start_distance == 0.6

    def finish(*successes):  # two vehicles end an episode each
        callback.update_locals({"dones": np.ones(2, bool), "infos": [{"is_success": s} for s in successes]})
        callback.on_step()

    finish(True, False)
    finish(False, False)  # 1 of 4: stays
    assert callback.stage == 0
    finish(True, True)  # the last 4: 3 of 4 >= 0.5: promoted
    assert callback.stage == 1 and callback.final
    assert venv.get_attr("incline_range_deg") == [(20.0, 30.0)] * 2
    obs = venv.reset()
    distance = np.linalg.norm(
        venv.vector_env.envs[0].sim.data.qpos[:3] - venv.vector_env.envs[0].sim.plane_centre
    )
    assert abs(distance - 0.8) < 0.1 and np.all(np.isfinite(obs))
    incline = venv.get_attr("sim")[0].incline_deg
    assert 20.0 <= incline <= 30.0
    rows = (tmp_path / "curriculum.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,wall_clock_s,stage") and len(rows) == 3


def test_review_keeps_the_last_vehicles_on_passed_stages_and_promotes_on_the_others(tmp_path):
    import stable_baselines3 as sb3
    from stable_baselines3.common.logger import Logger

    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.train.curriculum import Curriculum, CurriculumCallback

    venv = make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=4, seed=0, num_threads=1)
    model = sb3.PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))
    stages = ({"start_distance": 0.4}, {"start_distance": 0.6}, {"start_distance": 0.8})
    with pytest.raises(ValueError, match="review"):
        Curriculum(stages, review=0.95)
    callback = CurriculumCallback(
        Curriculum(stages, promote_at=0.5, window=2, review=0.5), tmp_path / "c.csv", clock=lambda: 0.0
    )
    callback.init_callback(model)
    callback.on_training_start(locals(), globals())
    distances = lambda: [c.start_distance for c in venv.get_attr("config")]  # noqa: E731
    assert distances() == [0.4] * 4  # nothing passed yet: every vehicle on the first stage

    def finish(successes):  # one episode ends on each vehicle
        callback.update_locals({"dones": np.ones(4, bool), "infos": [{"is_success": s} for s in successes]})
        callback.on_step()

    finish([False, False, True, True])  # the window's last two succeed
    assert callback.stage == 1 and distances() == [0.6, 0.6, 0.4, 0.4]
    # Only the two vehicles on stage 1 count: the reviewers' successes do not promote.
    finish([False, False, True, True])
    finish([False, False, True, True])
    assert callback.stage == 1
    finish([True, True, False, False])
    assert callback.stage == 2 and distances() == [0.8, 0.8, 0.6, 0.4]  # the latest passed stage first


def test_configure_start_is_checked_and_leaves_a_bad_request_undone(make_env):
    env = make_env("perch_gym/PerchCeiling-v0").unwrapped
    with pytest.raises(ValueError, match="start_distance"):
        env.configure_start(start_distance=0.12)  # the pads would start within 5 cm of the board
    with pytest.raises(ValueError, match="incline_deg"):
        env.configure_start(incline_deg=200.0)
    assert env.incline_range_deg == (0.0, 0.0) and env.config.start_distance == 1.0


def test_warm_start_and_curriculum_from_the_cli(tmp_path, ppo_run):
    import stable_baselines3 as sb3
    import torch

    src_zip = ppo_run[1] / "model.zip"
    warm = build_parser().parse_args(
        [
            "--out", str(tmp_path / "warm"), "--hyperparams", str(small_hyperparams(tmp_path, "ppo")),
            "--init-from", str(src_zip), "--curriculum",
            "--checkpoint-every", "256", "--eval-every", "512",
            "--eval-episodes", "2", "--final-episodes", "2",
            *SMALL["ppo"],
        ]
    )  # fmt: skip
    card = train(warm)
    assert card["init_from"]["policy"] == str(src_zip)
    assert card["curriculum"]["schedule"] == "default" and card["curriculum"]["reached_stage"] == 0
    assert (tmp_path / "warm" / "curriculum.csv").is_file()
    run = json.loads((tmp_path / "warm" / "run.json").read_text())
    assert run["curriculum_stage"] == 0

    def weights(path):
        return torch.cat([p.flatten() for p in sb3.PPO.load(path, device="cpu").policy.parameters()])

    def fresh():
        from perch_gym.sb3 import make_perch_vec_env

        venv = make_perch_vec_env(
            "perch_gym/PerchCeiling-v0", n_envs=2, seed=3, num_threads=1, action_type="attitude"
        )
        return torch.cat(
            [p.flatten() for p in sb3.PPO("MlpPolicy", venv, seed=3, device="cpu").policy.parameters()]
        )

    src, warmed = weights(src_zip), weights(tmp_path / "warm" / "model.zip")
    # 1024 steps of PPO move the copied weights a little; a fresh start is far from them.
    assert torch.norm(warmed - src) < 0.5 * torch.norm(fresh() - src)


def test_every_shipped_curriculum_stage_is_a_valid_start(make_env):
    from perch_gym.train.curriculum import load_curriculum

    for env_id in perch_gym.ENV_IDS:
        env = make_env(env_id, randomize=True).unwrapped
        curriculum = load_curriculum(env_id)
        for stage in curriculum.stages:
            env.configure_start(**stage)  # raises on a start that could touch the board or the floor
            obs, _ = env.reset(seed=1)
            assert np.all(np.isfinite(obs))
        assert curriculum.stages[-1]["incline_deg"] == gym.spec(env_id).kwargs.get(
            "incline_deg", [0.0, 180.0]
        )


@pytest.mark.parametrize(
    ("schedule", "env_ids"),
    [
        ("curriculum_reverse.yml", ("perch_gym/PerchWall-v0", "perch_gym/PerchGround-v0")),
        ("curriculum_flip_high.yml", ("perch_gym/PerchGround-v0",)),
        ("curriculum_flip_2m.yml", ("perch_gym/PerchGround-v0",)),
    ],
)
def test_every_reverse_curriculum_stage_is_a_valid_start_and_ends_at_the_task(schedule, env_ids, make_env):
    from pathlib import Path

    from perch_gym.train.curriculum import load_curriculum

    path = Path(perch_gym.train.__file__).parent / "hyperparams" / schedule
    for env_id in env_ids:
        env = make_env(env_id, randomize=True).unwrapped
        curriculum = load_curriculum(env_id, path)
        start: dict = {}
        for stage in curriculum.stages:
            start.update(stage)
            env.configure_start(**start)
            assert np.all(np.isfinite(env.reset(seed=1)[0]))
        # The last stage is the id's own task: level, 1 m away, randomised, the default noise.
        assert (env.config.start_attitude, env.config.start_distance) == (0.0, 1.0)
        assert env.randomize and env.config.reset_noise_scale == 1.0


class _ConstantModel:
    """Just what a callback reads of an SB3 model, acting with one constant action."""

    def __init__(self, venv, action):
        from stable_baselines3.common.logger import Logger

        self.env, self.action, self.num_timesteps = venv, np.asarray(action, dtype=np.float32), 0
        self.logger = Logger(folder=None, output_formats=[])

    def get_env(self):
        return self.env

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.tile(self.action, (len(obs), 1)), None


@pytest.mark.parametrize(("collective", "promoted"), [(-0.2, True), (0.0, False)])
def test_curriculum_promotes_on_deterministic_episodes_from_the_stage_start(tmp_path, collective, promoted):
    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.train.curriculum import Curriculum, CurriculumCallback

    # Upside down 0.2 m over the ground, a steady reverse collective of 0.2 settles onto the
    # pads and holds (rotors at hover speed at the start); no thrust lands at over 1.5 m/s.
    stages = (
        {"incline_deg": 180.0, "start_distance": 0.2, "start_attitude": 1.0, "reset_noise_scale": 0.3},
        {"start_distance": 1.0, "start_attitude": 0.0, "reset_noise_scale": 1.0},
    )
    curriculum = Curriculum(stages, promote_at=0.5, promote_on="evaluation", eval_episodes=2, eval_every=100)
    env_kwargs = {"action_type": "attitude", "max_episode_seconds": 3.0, "hold_seconds": 1.0}
    venv = make_perch_vec_env("perch_gym/PerchGround-v0", n_envs=2, seed=0, num_threads=1, **env_kwargs)
    model = _ConstantModel(venv, [collective, 0.0, 0.0, 0.0])
    callback = CurriculumCallback(
        curriculum, tmp_path / "c.csv", clock=lambda: 0.0, env_id="perch_gym/PerchGround-v0",
        env_kwargs=env_kwargs, eval_seed=123,
    )  # fmt: skip
    callback.init_callback(model)
    callback.on_training_start(locals(), globals())
    assert venv.get_attr("config")[0].start_attitude == 1.0
    callback.update_locals({"dones": np.zeros(2, bool), "infos": [{}, {}]})
    callback.on_step()  # the first step evaluates
    assert callback.stage == int(promoted)
    assert venv.get_attr("config")[0].start_attitude == (0.0 if promoted else 1.0)
    if not promoted:
        assert callback.success_rate == 0.0
        model.num_timesteps = 50  # under eval_every since the last evaluation: not judged again
        callback.on_step()
        assert callback.success_rate == 0.0 and callback._eval_seed == 125


def test_a_curriculum_judged_on_evaluation_needs_its_env():
    from perch_gym.train.curriculum import Curriculum, CurriculumCallback

    curriculum = Curriculum(({"start_distance": 1.0},), promote_on="evaluation")
    with pytest.raises(ValueError, match="env_id"):
        CurriculumCallback(curriculum, "unused.csv", clock=lambda: 0.0)
    with pytest.raises(ValueError, match="promote_on"):
        Curriculum(({"start_distance": 1.0},), promote_on="sometimes")


def tuned_args(tmp_path, hyperparams, src_zip, *extra):
    """A small PPO run into tmp_path/tuned from ``src_zip``, its actor frozen throughout."""
    return build_parser().parse_args(
        [
            "--out", str(tmp_path / "tuned"), "--hyperparams", str(hyperparams),
            "--init-from", str(src_zip), "--critic-warmup", "100000",
            "--checkpoint-every", "256", "--eval-every", "512",
            "--eval-episodes", "2", "--final-episodes", "2",
            *SMALL["ppo"], *extra,
        ]
    )  # fmt: skip


def test_critic_warmup_and_frozen_statistics_leave_the_source_actor_as_it_was(tmp_path, ppo_run):
    import stable_baselines3 as sb3
    import torch

    src_zip = ppo_run[1] / "model.zip"
    train(tuned_args(tmp_path, small_hyperparams(tmp_path, "ppo"), src_zip, "--freeze-normalisation"))
    before = sb3.PPO.load(src_zip, device="cpu").policy
    after = sb3.PPO.load(tmp_path / "tuned" / "model.zip", device="cpu").policy

    def flat(policy, part):
        return torch.cat([p.flatten() for p in part(policy).parameters()])

    actor = lambda p: torch.nn.ModuleList([p.mlp_extractor.policy_net, p.action_net])  # noqa: E731
    critic = lambda p: torch.nn.ModuleList([p.mlp_extractor.value_net, p.value_net])  # noqa: E731
    assert torch.equal(flat(before, actor), flat(after, actor)) and torch.equal(before.log_std, after.log_std)
    assert not torch.equal(flat(before, critic), flat(after, critic))  # the value function did learn

    def stats(path):
        loaded = Normalisation.load(path)
        return loaded.obs_mean, loaded.obs_var

    from perch_gym.sb3.normalisation import Normalisation
    from perch_gym.train.cli import CONSTANT_FEATURE_VAR

    mean, var = stats(ppo_run[1] / "model.vecnormalize.npz")
    tuned_mean, tuned_var = stats(tmp_path / "tuned" / "model.vecnormalize.npz")
    # Fixed through the run: the source's statistics, never-moving features at unit variance.
    np.testing.assert_array_equal(tuned_mean, mean)
    np.testing.assert_array_equal(tuned_var, np.where(var < CONSTANT_FEATURE_VAR, 1.0, var))


def test_a_warm_start_takes_the_action_noise_of_its_own_hyperparameters(tmp_path, ppo_run):
    import stable_baselines3 as sb3
    import torch
    import yaml

    src_zip = ppo_run[1] / "model.zip"  # the source
    block = yaml.safe_load(small_hyperparams(tmp_path, "ppo").read_text())
    block["perch_gym/PerchCeiling-v0"]["policy_kwargs"] = "dict(log_std_init=-3.5)"
    quiet = tmp_path / "quiet.yml"
    quiet.write_text(yaml.safe_dump(block))
    train(tuned_args(tmp_path, quiet, src_zip))
    before = sb3.PPO.load(src_zip, device="cpu").policy
    after = sb3.PPO.load(tmp_path / "tuned" / "model.zip", device="cpu").policy
    assert torch.max(torch.abs(before.log_std)) < 0.5  # trained a little from 0, SB3's default
    assert torch.equal(after.log_std, torch.full((4,), -3.5))  # frozen by the warm-up, so exact
    assert torch.equal(before.action_net.weight, after.action_net.weight)
