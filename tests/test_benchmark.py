"""The benchmark: metrics on hand-made traces, the schema, determinism, resume, bad policy files."""

import json
import math
import shutil
import zipfile
from dataclasses import replace

import numpy as np
import pytest

from perch_gym.baselines.benchmark import BenchmarkConfig, aggregate, metrics, run_benchmark
from perch_gym.baselines.benchmark import runner as benchmark
from perch_gym.baselines.benchmark.batches import run_task
from perch_gym.baselines.benchmark.report import SCHEMA_PATH
from perch_gym.baselines.benchmark.tasks import EpisodeTask
from perch_gym.control.hover import HoverController
from perch_gym.envs.observation import OBS_SIZE, OBS_SLICES

HOLD_START = "tests.test_benchmark:HoldStart"  # module:factory, importable in worker processes
PPO = "ppo_PerchCeiling-v0"


class HoldStart:
    """Hand-made policy: hover at the first observation's position (rebuilt at each episode start)."""

    def __init__(self, env):
        self.env, self.controller = env, None

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if self.controller is None or (episode_start is not None and np.any(episode_start)):
            sim = self.env.unwrapped.sim
            start = np.asarray(obs[OBS_SLICES["position"]], dtype=float)
            self.controller = HoverController(sim.mass_kg, sim.params.rotor.max_thrust_n, start)
        return self.controller.predict(obs, state)


# ------------------------------------------------------------------ hand-made traces
# 12 rows, 0.5 s apart. Tilt (body +z from plane +z, deg): starts at 60, first more than
# 5 deg from its start at row 2 (70 deg, t = 1.0), first within perch_tilt 10 deg at row 4
# (8 deg, t = 2.0): tilt time 1.0 s. Perched rows 4 and 6..11: the final stretch starts at
# row 6 (t = 3.0). First pad contact at row 3 with 0.7 m/s. Perched power (420 + 6 x 350) / 7
# = 360 W against 500 W hover: saving 0.28. Energy 100 J/s: at t = 3.0 + 2.0, 500 J.
TILT_DEG = [60, 62, 70, 30, 8, 5, 3, 2, 2, 2, 2, 2]
PERCHED = [0, 0, 0, 0, 1, 0, 1, 1, 1, 1, 1, 1]
POWER = [500, 520, 540, 560, 420, 450, 350, 350, 350, 350, 350, 350]


def hand_trace(rows=12):
    trace = metrics.Trace()
    for k in range(rows):
        tilt = math.radians(TILT_DEG[k])
        obs = np.zeros(OBS_SIZE, dtype=np.float32)
        rotation = np.array(
            [[1, 0, 0], [0, math.cos(tilt), math.sin(tilt)], [0, -math.sin(tilt), math.cos(tilt)]]
        )
        obs[OBS_SLICES["rotation"]] = rotation.ravel()  # column 2 (body +z) = (0, sin, cos)
        info = {
            "time_s": 0.5 * k,
            "position": np.array([0.0, 0.1 * k, -1.0 + 0.08 * k]),
            "velocity": np.zeros(3),
            "power_w": POWER[k],
            "energy_j": 50.0 * k,
            "perched": bool(PERCHED[k]),
            "guard_contacts": np.array([k >= 3, False, False, False]),
            "crashed": False,
            "impact_speed_m_s": {3: 0.7, 4: 0.2}.get(k, 0.0),
            "hover_power_w": 500.0,
            "is_success": True,
        }
        trace.record(obs, info)
        if k:
            trace.compute_s.append(0.002)
    return trace


def test_metrics_of_a_hand_made_trace_equal_the_hand_computed_values():
    result = metrics.episode_metrics(hand_trace(), perch_tilt_deg=10.0)
    assert result["success"] is True and result["crashed"] is False and result["steps"] == 11
    assert result["time_to_perch_s"] == pytest.approx(3.0)
    assert result["tilt_time_s"] == pytest.approx(1.0)
    assert result["impact_speed_m_s"] == pytest.approx(0.7)
    # Holding power: rows of the final perched stretch in the last 2 s (t = 3.5 .. 5.5 s).
    assert result["perched_power_w"] == pytest.approx(350.0)
    assert result["power_saving"] == pytest.approx(0.30)
    assert result["energy_to_perch_plus_2s_j"] == pytest.approx(500.0)
    assert result["compute_ms_per_step"] == pytest.approx(2.0)


def test_metrics_are_undefined_where_the_episode_does_not_get_there():
    short = metrics.episode_metrics(hand_trace(rows=10), perch_tilt_deg=10.0)  # ends at 4.5 s < 3 + 2
    assert short["time_to_perch_s"] == pytest.approx(3.0) and short["energy_to_perch_plus_2s_j"] is None
    never = metrics.episode_metrics(hand_trace(rows=3), perch_tilt_deg=10.0)
    assert (
        never["time_to_perch_s"] is None and never["perched_power_w"] is None and never["tilt_time_s"] is None
    )
    assert never["impact_speed_m_s"] is None and never["power_saving"] is None
    assert metrics.final_perch_index(np.ones(4, bool)) == 0
    assert metrics.final_perch_index(np.array([1, 1, 0], bool)) is None
    level = np.tile([0.0, 0.0, 1.0], (5, 1))  # the start already satisfies the target
    assert metrics.tilt_time_s(np.arange(5.0), level, 10.0) == 0.0


def test_position_rmse_is_about_the_mean():
    points = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 2, 0], [0, -2, 0]]) + [0.3, -4.0, 7.0]
    assert metrics.position_rmse_m(points) == pytest.approx(math.sqrt(2.5))


def test_cell_record_counts_successes_with_the_wilson_interval():
    def episode(index, success, power):
        result = {"success": success, "crashed": not success, "perched_power_w": power}
        result.update(dict.fromkeys(set(aggregate.NOMINAL_METRICS) - {"perched_power_w"}))
        return {
            "task": {"index": index, "seed": 10 + index, "kind": "nominal"},
            "result": result,
            "error": None,
        }

    episodes = [episode(0, True, 300.0), episode(1, False, None), episode(2, True, 340.0)]
    episodes.append({"task": {"index": 3, "seed": 13, "kind": "nominal"}, "result": None, "error": "boom"})
    record = aggregate.cell_record("p", 90.0, "nominal", episodes)
    assert record["successes"] == 2 and record["episodes"] == 4 and record["success_rate"] == 0.5
    # 2 of 4: centre (0.5 + 0.4802) / 1.9604 = 0.5, half 1.96 sqrt(0.0625 + 0.0600) / 1.9604 = 0.3506
    assert record["success_ci95"] == pytest.approx([0.1500, 0.8500], abs=1e-4)
    assert record["metrics"]["perched_power_w"] == {"mean": 320.0, "std": 20.0, "n": 2}
    assert record["metrics"]["time_to_perch_s"]["n"] == 0 and record["errors"] == ["boom"]
    assert record["seeds"] == [10, 11, 12, 13] and record["crash_rate"] == pytest.approx(1 / 4)


def test_episode_seeds_depend_on_every_part_of_the_name():
    seeds = {
        benchmark.episode_seed(0, "a", 0.0, "nominal", 0),
        benchmark.episode_seed(1, "a", 0.0, "nominal", 0),
        benchmark.episode_seed(0, "b", 0.0, "nominal", 0),
        benchmark.episode_seed(0, "a", 45.0, "nominal", 0),
        benchmark.episode_seed(0, "a", 0.0, "gust", 0),
        benchmark.episode_seed(0, "a", 0.0, "nominal", 1),
    }
    assert len(seeds) == 6 and all(0 <= s < 2**31 for s in seeds)
    assert benchmark.episode_seed(0, "a", 0.0, "nominal", 0) == benchmark.episode_seed(
        0, "a", 0.0, "nominal", 0
    )


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("inclines", (0.0, 200.0), "--inclines"),
        ("episodes", 0, "--episodes"),
        ("workers", 0, "--workers"),
        ("backend", "mpi", "--backend"),
        ("gust_seconds", -1.0, "--gust-seconds"),
        ("gust_episodes", 0, "--gust-episodes"),
    ],
)
def test_bad_options_name_the_option_and_its_range(field, value, match):
    with pytest.raises(ValueError, match=match):
        BenchmarkConfig(**{field: value}).check()


# ------------------------------------------------------------------ whole runs
def small_config(out, **changes):
    base = {
        "policies": (HOLD_START, PPO),
        "inclines": (0.0, 90.0),
        "episodes": 2,
        "seed": 3,
        "wind": True,
        "gust_seconds": 0.5,
        "episode_seconds": 3.0,
        "out": str(out),
        "workers": 1,
        "video": False,
    }
    return BenchmarkConfig(**{**base, **changes})


def without_timings(records):
    """Records minus the wall-clock metric, which is the only thing allowed to differ."""
    stripped = json.loads(json.dumps(records))
    for record in stripped:
        for name in aggregate.TIMING_METRICS:
            record["metrics"].pop(name, None)
    return stripped


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return out, run_benchmark(small_config(out), progress=False)


def test_results_validate_against_the_schema_and_hold_every_output(first_run):
    import jsonschema

    out, outcome = first_run
    results = json.loads((out / "results.json").read_text())
    jsonschema.validate(results, json.loads(SCHEMA_PATH.read_text()))
    assert len(results["records"]) == 2 * 2 * 2  # policies x inclines x conditions
    assert [p["action_type"] for p in results["policies"]] == ["rates", "attitude"]
    hold = [r for r in results["records"] if r["policy"] == "HoldStart" and r["condition"] == "nominal"]
    assert all(r["success_rate"] == 0.0 and r["crash_rate"] == 0.0 for r in hold)  # hovers, never perches
    assert all(r["metrics"]["compute_ms_per_step"]["n"] == 2 for r in hold)
    gust = [r for r in results["records"] if r["condition"] == "gust"]
    assert all(r["metrics"]["hover_rmse_m"]["n"] == 2 for r in gust)
    assert (
        results["generalisation"][0]["policy"] == PPO
        and results["generalisation"][0]["trained_at_deg"] == 0.0
    )
    assert set(results["aggregates"]["policies"]) == {"HoldStart", PPO}
    assert results["aggregates"]["policies"]["HoldStart"]["iqm"] == 0.0
    for name in ("results.md", "results.csv", "success_power.png", "trajectories.png", "gust.png"):
        assert (out / name).stat().st_size > 100
    assert "| HoldStart | 90 | 0/2" in (out / "results.md").read_text()
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 8
    assert not list(out.rglob(".*.tmp*"))  # no temporary file left behind


def test_resume_recomputes_nothing_and_only_the_missing_or_torn_episodes(first_run, tmp_path):
    out, outcome = first_run
    assert outcome.computed == 2 * 2 * 2 * 2 + 2 * 2  # + hovering references
    run = tmp_path / "run"
    shutil.copytree(out, run)  # resume a copy: the first run's folder stays as it wrote it
    resumed = run_benchmark(small_config(run, resume=True), progress=False)
    assert resumed.computed == 0 and resumed.cached == outcome.computed
    assert resumed.results["records"] == outcome.results["records"]
    # an interrupted run: two episodes missing, one cache file torn; only those three run again
    files = sorted((run / "episodes").glob("*.json"))
    files[0].unlink()
    files[1].unlink()
    files[2].write_text('{"task": {')
    again = run_benchmark(small_config(run, resume=True), progress=False)
    assert again.computed == 3
    assert without_timings(again.results["records"]) == without_timings(outcome.results["records"])
    fewer_gusts = run_benchmark(small_config(run, resume=True, gust_episodes=1), progress=False)
    assert fewer_gusts.computed == 0 and fewer_gusts.cached == 2 * 2 * 2 + 2 * 2 * 1 + 2 * 1
    assert all(r["episodes"] == 1 for r in fewer_gusts.results["records"] if r["condition"] == "gust")
    # Another seed: the episodes of the same policy, incline and index in the cache are not reused.
    small = {"policies": (HOLD_START,), "inclines": (0.0,), "episodes": 1, "wind": False}
    other_seed = run_benchmark(small_config(run, resume=True, seed=4, **small), progress=False)
    assert other_seed.cached == 0 and other_seed.computed == 1


# Two more whole runs (~35 s on 2 loaded cores; a small two-worker run costs ~18 s of worker start-up).
# By default: resume above, and what the equality rests on, each episode seeded by its name alone
# (test_episode_seeds_depend_on_every_part_of_the_name) and a seeded episode repeating (test_env.py).
@pytest.mark.slow
def test_same_seed_same_results_across_worker_counts_and_another_request_reuses_nothing(first_run, tmp_path):
    out, outcome = first_run
    parallel = run_benchmark(small_config(tmp_path, workers=2), progress=False)
    assert parallel.computed == outcome.computed == 2 * 2 * 2 * 2 + 2 * 2  # + hovering references
    assert without_timings(parallel.results["records"]) == without_timings(outcome.results["records"])
    assert parallel.results["aggregates"] == outcome.results["aggregates"]
    other_seed = run_benchmark(small_config(tmp_path, resume=True, seed=4, wind=False), progress=False)
    assert other_seed.cached == 0  # a different request never reuses another's episodes


def test_a_missing_or_corrupt_policy_file_is_named_and_the_others_are_written(tmp_path, capsys, monkeypatch):
    from perch_gym.cli import main

    # the scripted policy as it is before baselines/scripted/policy.py lands (and whenever it fails to import)
    monkeypatch.setattr(benchmark, "SCRIPTED_SOURCE", "perch_gym.baselines.no_such_module:Scripted")
    corrupt = tmp_path / "ppo_corrupt.zip"
    corrupt.write_bytes(b"not a zip at all")
    missing = tmp_path / "nowhere" / "sac_missing.zip"
    argv = ["benchmark", "--policies", HOLD_START, str(missing), str(corrupt), "scripted", "--inclines", "45"]
    argv += ["--episodes", "1", "--episode-seconds", "0.5", "--workers", "1", "--no-video"]
    code = main(argv + ["--out", str(tmp_path / "out")])
    assert code == benchmark.EXIT_POLICY_ERROR
    stderr = capsys.readouterr().err
    assert "sac_missing.zip" in stderr and "ppo_corrupt.zip" in stderr
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    errors = " ".join(e["error"] for e in results["errors"])
    assert "sac_missing.zip" in errors and "ppo_corrupt.zip" in errors
    assert [r["policy"] for r in results["records"]] == ["HoldStart"]
    md = (tmp_path / "out" / "results.md").read_text()
    assert "ppo_corrupt.zip" in md and "| HoldStart | 45 |" in md
    assert results["unavailable"][0]["policy"] == "scripted"
    assert "scripted: not available (ModuleNotFoundError" in md


def test_the_perched_gust_test_holds_a_perched_vehicle_still():
    from perch_gym.policies import policy_files

    task = EpisodeTask(PPO, str(policy_files(PPO)), "attitude", 0.0, "gust", 0, 5, False, 4.0, 1.0, True)
    result = run_task(task)
    assert result["perched"] and result["held"] and result["gust_start_s"] >= 1.0
    hover = run_task(EpisodeTask("hover", "hover", "rates", 0.0, "hover", 0, 5, False, 4.0, 1.0, True))
    assert hover["held"] and hover["rmse_m"] > 10 * result["rmse_m"]  # the paper: 0.06 m vs 0.003 m
    assert len(hover["error_m"]) == 10 and hover["error_dt_s"] == pytest.approx(0.1)


@pytest.mark.slow  # Ray (~250 MB, ~10 s to start) is an optional extra; .ci/run installs it for the slow part
def test_ray_backend_gives_the_local_results(first_run, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'perch_gym[ray]'")
    out, outcome = first_run
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        config = small_config(tmp_path, policies=(PPO,), backend="ray")
        remote = run_benchmark(config, progress=False)
    finally:
        ray.shutdown()
    local = [r for r in outcome.results["records"] if r["policy"] == PPO]
    assert without_timings(remote.results["records"]) == without_timings(local)


def test_policies_with_clashing_names_get_told_apart_and_repeats_dropped(tmp_path):
    import shutil

    from perch_gym.policies import policy_files

    for run in ("run_a", "run_b"):
        (tmp_path / run).mkdir()
        shutil.copy(policy_files(PPO), tmp_path / run / "model.zip")
    a, b = str(tmp_path / "run_a" / "model.zip"), str(tmp_path / "run_b" / "model.zip")
    entries = benchmark.resolve_policies((a, b, a, HOLD_START))
    assert [e.name for e in entries] == ["run_a/model", "run_b/model", "HoldStart"]
    assert entries[0].digest == entries[1].digest and entries[0].action_type == "rates"  # no card beside it
    assert len(entries[2].digest) == 16  # the factory's source file


def test_a_wrong_algorithm_file_is_named_and_the_good_policy_is_written(tmp_path, capsys):
    """A zip of an algorithm perch_gym does not load, a card naming the wrong one: exit 2, the rest run."""
    import shutil

    import stable_baselines3 as sb3

    from perch_gym.cli import main
    from perch_gym.policies import POLICY_DIR
    from perch_gym.sb3 import make_perch_vec_env

    a2c = tmp_path / "ppo_really_a2c.zip"  # named like a PPO file
    sb3.A2C("MlpPolicy", make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=1, num_threads=1)).save(a2c)
    carded = tmp_path / "sac_carded.zip"
    shutil.copy(POLICY_DIR / "sac_PerchCeiling-v0.zip", carded)
    card = json.loads((POLICY_DIR / "sac_PerchCeiling-v0.json").read_text())
    carded.with_suffix(".json").write_text(json.dumps({**card, "algorithm": "ppo"}))
    argv = ["benchmark", "--policies", PPO, str(a2c), str(carded), "--inclines", "0", "--episodes", "1"]
    argv += ["--episode-seconds", "0.5", "--workers", "1", "--no-video", "--out", str(tmp_path / "out")]
    assert main(argv) == benchmark.EXIT_POLICY_ERROR
    stderr = capsys.readouterr().err
    assert "ppo_really_a2c.zip holds no model perch_gym loads" in stderr and "Traceback" not in stderr
    assert "sac_carded.zip holds a SAC model, but its card" in stderr and "sac_carded.json" in stderr
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert [r["policy"] for r in results["records"]] == [PPO]
    errors = {e["policy"]: e["error"] for e in results["errors"]}
    assert len(errors) == 2 and all(name in " ".join(errors.values()) for name in (a2c.name, carded.name))


@pytest.mark.parametrize(
    "option, value",
    [("--episodes", "0"), ("--gust-seconds", "0"), ("--workers", "0"), ("--inclines", "400")],
)
def test_a_bad_cli_value_exits_2_naming_it_before_any_work(tmp_path, capsys, option, value):
    from perch_gym.cli import main

    argv = ["benchmark", "--policies", HOLD_START, option, value, "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"perch-gym benchmark: error: {option} must be" in err and value in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def _spoilt_copies(folder):
    """Copies of a shipped policy that each cannot load (or could not fly); name -> the file to name."""
    from perch_gym.policies import POLICY_DIR

    def copy(stem):
        shutil.copy(POLICY_DIR / f"{PPO}.zip", folder / f"{stem}.zip")
        shutil.copy(POLICY_DIR / f"{PPO}.vecnormalize.npz", folder / f"{stem}.vecnormalize.npz")
        return folder / f"{stem}.zip"

    with open(copy("npy_stats").with_suffix(".vecnormalize.npz"), "wb") as handle:
        np.save(handle, np.zeros(32))
    truncated = copy("truncated_stats").with_suffix(".vecnormalize.npz")
    truncated.write_bytes(truncated.read_bytes()[:1000])
    copy("unknown_env").with_suffix(".json").write_text(json.dumps({"env_id": "perch_gym/Nowhere-v0"}))
    copy("evil_action").with_suffix(".json").write_text(json.dumps({"env_kwargs": {"action_type": "evil"}}))
    with np.load(copy("five_stats").with_suffix(".vecnormalize.npz")) as data:
        stats = {**data, "obs_mean": np.zeros(5), "obs_var": np.ones(5)}
    np.savez(folder / "five_stats.vecnormalize.npz", **stats)
    nested = folder / "nested_data.zip"
    with zipfile.ZipFile(nested, "w") as archive:
        archive.writestr("data", "[" * 200_000 + "]" * 200_000)
    return {
        "npy_stats": "npy_stats.vecnormalize.npz",
        "truncated_stats": "truncated_stats.vecnormalize.npz",
        "unknown_env": "unknown_env.json",
        "evil_action": "evil_action.json",
        "five_stats": "five_stats.vecnormalize.npz",
        "nested_data": "nested_data.zip",
    }


def test_policies_that_cannot_load_or_fly_are_named_and_the_others_are_written(tmp_path, capsys):
    """Each of these crashed the whole run (TypeError, BadZipFile, NameNotFound, RecursionError)
    or gave a 0% row and exit 0."""
    from perch_gym.cli import main

    bad = _spoilt_copies(tmp_path)
    argv = ["benchmark", "--policies", HOLD_START, *(str(tmp_path / f"{s}.zip") for s in bad)]
    argv += ["--inclines", "45", "--episodes", "1", "--episode-seconds", "0.5", "--workers", "1"]
    assert main(argv + ["--no-video", "--out", str(tmp_path / "out")]) == benchmark.EXIT_POLICY_ERROR
    stderr = capsys.readouterr().err
    assert "Traceback" not in stderr
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    assert [r["policy"] for r in results["records"]] == ["HoldStart"]
    errors = {e["policy"]: e["error"] for e in results["errors"]}
    assert len(errors) == len(bad)
    for stem, named in bad.items():
        assert any(named in error for error in errors.values()), stem
        assert named in stderr, stem


class RaisesInFlight:
    """A policy that loads and then raises at its first action."""

    def __init__(self, env):
        self.env = env

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        raise RuntimeError("this policy cannot fly")


def test_an_episode_that_raised_shows_in_every_output_and_fails_the_run(tmp_path, capsys):
    from perch_gym.cli import main

    argv = ["benchmark", "--policies", HOLD_START, "tests.test_benchmark:RaisesInFlight", "--inclines", "0",
            "--episodes", "1", "--episode-seconds", "0.5", "--workers", "1", "--no-video"]  # fmt: skip
    assert main(argv + ["--out", str(tmp_path)]) == benchmark.EXIT_POLICY_ERROR
    console = capsys.readouterr().out
    for text in (console, (tmp_path / "results.md").read_text(), (tmp_path / "results.csv").read_text()):
        assert "this policy cannot fly" in text
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert rows[0].endswith(",errors") and rows[1].endswith(",")  # HoldStart flew without one


def test_resume_flies_again_a_cache_entry_that_does_not_validate(tmp_path):
    config = small_config(tmp_path, policies=(HOLD_START,), inclines=(0.0,), episodes=2, wind=False)
    first = run_benchmark(config, progress=False)
    files = sorted((tmp_path / "episodes").glob("*.json"))
    assert first.computed == 2 and len(files) == 2
    for spoilt in ({"result": None}, {"result": {"bogus": 1}}, {"error": "boom"}):
        episode = json.loads(files[0].read_text())
        files[0].write_text(json.dumps({**episode, **spoilt}))
        resumed = run_benchmark(replace(config, resume=True), progress=False)
        assert (resumed.computed, resumed.cached) == (1, 1), spoilt
        assert without_timings(resumed.results["records"]) == without_timings(first.results["records"])
    files[1].write_text(json.dumps([1, 2]))  # JSON, but not an episode
    assert run_benchmark(replace(config, resume=True), progress=False).computed == 1


def test_each_policy_is_filmed_where_it_was_made_to_perch(tmp_path):
    """A specialist at its card's incline (elsewhere it crashes); the pipeline, a generalist at every one."""
    config = BenchmarkConfig(inclines=(0.0, 90.0, 180.0), episodes=1, wind=False, out=str(tmp_path))
    names = ("scripted", "ppo_PerchCeiling-v0", "dagger_PerchGround-v0", "ppo_Perch-v0")
    entries = benchmark.resolve_policies(names)
    videos = [t for t in benchmark.build_tasks(config, entries) if t.kind == "video"]
    filmed = {(t.policy, t.incline_deg) for t in videos}
    assert filmed == {
        ("ppo_PerchCeiling-v0", 0.0), ("dagger_PerchGround-v0", 180.0),
        *(("ppo_Perch-v0", a) for a in (0.0, 90.0, 180.0)), *(("scripted", a) for a in (0.0, 90.0, 180.0)),
    }  # fmt: skip
    assert len({t.video_path for t in videos}) == len(videos)  # one file each
    assert any(t.video_path.endswith("ppo_PerchCeiling-v0_0deg.mp4") for t in videos)


# ------------------------------------------------------------------ the mission
def test_a_mission_is_flown_when_the_perch_is_held_to_the_end_and_never_lost():
    # The hand trace: perched at row 4 (2.0 s), off at row 5, perched from row 6 (3.0 s) to the end.
    # With a 1 s hold, the bounce at row 5 comes before any held perch: flown, 550 J (50 J a row).
    flown = metrics.mission_metrics(hand_trace(), perch_tilt_deg=10.0, hold_s=1.0)
    assert flown["success"] and flown["mission_energy_j"] == pytest.approx(550.0)
    assert flown["failed_energy_j"] is None
    assert metrics.held_perch_index(np.arange(12) * 0.5, np.array(PERCHED, bool), 1.0) == 8
    # Held for 0.5 s at rows 6..7, then off at row 8 only (0.5 s, up to the next row on): a blink,
    # not a loss. Off at rows 8 and 9 (1.0 s): the env says perched at the end, but the mission
    # failed (its energy apart).
    trace = hand_trace()
    trace.perched[8] = False
    blink = metrics.mission_metrics(trace, perch_tilt_deg=10.0, hold_s=0.5)
    assert (
        blink["success"] and metrics.longest_time_off(np.arange(12) * 0.5, np.array(trace.perched), 7) == 0.5
    )
    trace.perched[9] = False
    lost = metrics.mission_metrics(trace, perch_tilt_deg=10.0, hold_s=0.5)
    assert not lost["success"] and lost["mission_energy_j"] is None
    assert lost["failed_energy_j"] == pytest.approx(550.0)
    never = metrics.mission_metrics(hand_trace(rows=3), perch_tilt_deg=10.0, hold_s=1.0)
    assert not never["success"] and never["failed_energy_j"] == pytest.approx(100.0)


def _mission_episodes(policy: str, energies: list[float | None], incline: float = 0.0) -> list[dict]:
    return [
        {
            "task": {"policy": policy, "incline_deg": incline, "kind": "mission", "index": k, "seed": k},
            "result": {"success": e is not None, "crashed": False, "mission_energy_j": e,
                       **{m: None for m in aggregate.MISSION_METRICS if m != "mission_energy_j"}},
        }
        for k, e in enumerate(energies)
    ]  # fmt: skip


def test_mission_aggregates_weigh_a_failure_below_any_flown_mission_then_energy():
    episodes = _mission_episodes("scripted", [100.0, 110.0, 120.0, None])
    episodes += _mission_episodes("frugal", [60.0, 70.0, None, None])  # cheaper, but fails twice
    records = [
        aggregate.cell_record(p, 0.0, "mission", [e for e in episodes if e["task"]["policy"] == p])
        for p in ("scripted", "frugal")
    ]
    assert records[0]["success_rate"] == 0.75 and records[0]["metrics"]["mission_energy_j"]["mean"] == 110.0
    assert records[0]["metrics"]["failed_energy_j"]["n"] == 0  # a failed mission's energy: None here
    low, high = records[0]["metrics"]["mission_energy_j"]["ci95"]
    assert 100.0 <= low <= 110.0 <= high <= 120.0
    result = aggregate.mission_aggregates(episodes, records, ["scripted", "frugal"], [0.0], seed=0)
    frugal = result["policies"]["frugal"]
    assert frugal["success"] == 0.5 and frugal["energy_ratio"]["0"] == pytest.approx(65.0 / 110.0)
    # P(frugal's mission better than scripted's) over the 4 x 4 pairs: its two flown ones beat
    # all four (8), its two failures lose to the three flown and tie the failure (2 x 0.5): 9/16.
    assert frugal["improvement_over_reference"] == pytest.approx(9 / 16)
    assert frugal["improvement_ci95"][0] <= 9 / 16 <= frugal["improvement_ci95"][1]
    assert "improvement_over_reference" not in result["policies"]["scripted"]


def test_a_mission_run_batches_its_episodes_and_writes_its_table(tmp_path):
    import jsonschema

    config = small_config(tmp_path / "out", mission=True, mission_seconds=1.0, wind=False, inclines=(0.0,))
    outcome = run_benchmark(config, progress=False)
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    jsonschema.validate(results, json.loads(SCHEMA_PATH.read_text()))
    missions = [r for r in results["records"] if r["condition"] == "mission"]
    assert {r["policy"] for r in missions} == {"HoldStart", PPO} and all(r["episodes"] == 2 for r in missions)
    assert all(r["success_rate"] == 0.0 for r in missions)  # 1 s: too short to perch and hold
    assert all(r["metrics"]["failed_energy_j"]["n"] == 2 for r in missions)
    assert "## Mission (1 s: perch and stay perched)" in (tmp_path / "out" / "results.md").read_text()
    tasks = [e["task"] for e in outcome.episodes if e["task"]["kind"] == "mission"]
    assert tasks and all(t["episode_seconds"] == 1.0 for t in tasks)
    # The batch flew what each mission flies alone.
    for episode in (e for e in outcome.episodes if e["task"]["kind"] == "mission"):
        alone = run_task(EpisodeTask(**episode["task"]))
        assert alone["failed_energy_j"] == pytest.approx(episode["result"]["failed_energy_j"], abs=1e-9)
