"""Small edges: result files take the user's umask; start_distance states the range it accepts."""

from __future__ import annotations

import math
import os
import re
import stat

import gymnasium as gym
import pytest

import perch_gym  # noqa: F401
from perch_gym.envs.perch import PerchEnv
from perch_gym.util.atomic_files import save_figure_atomic, write_csv_atomic, write_json_atomic


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_result_files_get_the_mode_of_any_new_file_of_the_user(tmp_path, umask, mode):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    before = os.umask(umask)
    try:
        paths = [
            write_json_atomic(tmp_path / "r.json", {"a": 1}),
            write_csv_atomic(tmp_path / "r.csv", ["a"], [[1]]),
        ]
        figure = plt.figure()
        paths.append(save_figure_atomic(figure, tmp_path / "r.png"))
        plt.close(figure)
        with open(tmp_path / "plain.txt", "w") as handle:  # what the user's own tools would create
            handle.write("x")
    finally:
        os.umask(before)
    assert stat.S_IMODE((tmp_path / "plain.txt").stat().st_mode) == mode
    assert {p.name: stat.S_IMODE(p.stat().st_mode) for p in paths} == {p.name: mode for p in paths}


@pytest.mark.parametrize("randomize", [False, True])
def test_start_distance_accepts_exactly_the_range_it_states(randomize, make_env):
    doc = PerchEnv.__doc__
    assert (
        "| `start_distance` | float | `1.0` | start from the board centre along plane -z, m, in [0.335, 2.5]"
        in doc
    )
    note = " ".join(doc[doc.index("(*) At least") :].split())
    default, randomized = (
        float(x) for x in re.findall(r"(\d\.\d{3}) m (?:by default|with ``randomize=True``)", note)
    )
    method = " ".join(PerchEnv.min_start_distance.__doc__.split())
    ceiling, wall, ground = (
        float(x) for x in re.findall(r"(\d\.\d{3}) m (?:at the ceiling|at the wall|over the ground)", method)
    )
    extra = randomized - default  # the randomised start's extra noise along the normal
    cases = [("perch_gym/Perch-v0", {}, randomized if randomize else default)] + [
        ("perch_gym/Perch-v0", {"incline_deg": incline}, least + (extra if randomize else 0.0))
        for incline, least in ((0.0, ceiling), (90.0, wall), (180.0, ground))
    ]
    for env_id, kwargs, stated in cases:
        env = make_env(env_id, randomize=randomize, **kwargs).unwrapped
        assert stated == pytest.approx(env.min_start_distance(), abs=1e-3)
        stated = math.ceil(env.min_start_distance() * 1000.0) / 1000.0
        make_env(env_id, randomize=randomize, start_distance=stated, **kwargs)
        make_env(env_id, randomize=randomize, start_distance=2.5, **kwargs)
        with pytest.raises(ValueError, match=rf"start_distance must be in \[{stated:.3f}, 2.5\] m here"):
            make_env(env_id, randomize=randomize, start_distance=stated - 0.002, **kwargs)
    with pytest.raises(ValueError, match=r"start_distance must be in \[0.0, 2.5\]"):
        make_env("perch_gym/Perch-v0", start_distance=2.6)


@pytest.mark.parametrize(
    "argv, option",
    [
        (["demo", "--incline", "400"], "--incline"),
        (["demo", "--width", "0"], "--width"),
        (["perf", "--steps", "0"], "--steps"),
        (["train", "--n-envs", "0"], "--n-envs"),
        (["train", "--env-kwargs", "{not json"], "--env-kwargs"),
        (["imitate", "--rounds", "-1"], "--rounds"),
    ],
)
def test_a_refused_value_prints_its_message_and_exits_2_without_a_traceback(tmp_path, capsys, argv, option):
    from perch_gym.cli import main

    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"perch-gym {argv[0]}: error: {option} must be" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"incline_deg": "90"}, r"incline_deg must be a number in \[0.0, 180.0\], got '90'"),
        ({"plane_yaw_deg": "0"}, r"plane_yaw_deg must be a number in \[-360.0, 360.0\], got '0'"),
        ({"height": "480"}, r"height must be an integer in \[16, 4096\], got '480'"),
        ({"width": 64.5}, r"width must be an integer in \[16, 4096\], got 64.5"),
        ({"vehicle": {"mass_kg": "1"}}, r"vehicle\['mass_kg'\] must be a number in \[0.2, 5.0\], got '1'"),
        ({"vehicle": {"pad_friction": True}}, r"vehicle\['pad_friction'\] must be a number"),
        ({"start_distance": "1.0"}, r"start_distance must be a number"),
        ({"plane_offset": ("0", "0", "0")}, r"plane_offset must be 3 numbers, each in \[-2.0, 2.0\]"),
        (
            {"render_mode": 1},
            r"render_mode must be one of \['human', 'rgb_array', 'depth_array'\] or None, got 1",
        ),
    ],
)
def test_an_env_argument_of_the_wrong_type_is_refused_naming_it(kwargs, match, make_env):
    with pytest.raises(ValueError, match=match):
        make_env("perch_gym/PerchCeiling-v0", **kwargs)


def test_integral_sizes_and_collected_frames_are_still_accepted():
    # gym.make itself under test: it turns "rgb_array_list" into a RenderCollection over "rgb_array".
    env = gym.make("perch_gym/PerchCeiling-v0", render_mode="rgb_array_list", width=64.0, height=48)
    assert (env.unwrapped.width, env.unwrapped.height) == (64, 48)
    assert type(env.unwrapped.width) is int and env.unwrapped.render_mode == "rgb_array"
    env.close()


@pytest.mark.parametrize("name, least", [("torque_to_thrust", 0.001), ("reverse_thrust_ratio", 0.1)])
def test_vehicle_ranges_exclude_the_zero_that_divided_by_zero_and_their_least_value_flies(
    name, least, make_env
):
    # 0 was allowed and raised ZeroDivisionError: at construction (no shaft power to calibrate the
    # efficiency on) and at the first reversed step (no reverse thrust to allocate).
    import numpy as np

    with pytest.raises(ValueError, match=rf"vehicle\['{name}'\] must be in \[{least}, .*\], got 0.0"):
        make_env("perch_gym/PerchCeiling-v0", vehicle={name: 0.0})
    env = make_env("perch_gym/PerchCeiling-v0", vehicle={name: least})
    env.reset(seed=0)
    for _ in range(20):  # a reversed collective: the case that divided by zero
        obs, *_ = env.step(np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    assert np.all(np.isfinite(obs))


def test_no_working_opengl_names_the_backend_and_the_fix(monkeypatch, capsys, tmp_path, make_env):
    import mujoco

    from perch_gym.cli import main
    from perch_gym.envs.rendering import RenderingUnavailable

    def no_context(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded into this process")

    monkeypatch.setattr(mujoco, "Renderer", no_context)
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    env = make_env("perch_gym/PerchCeiling-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(RenderingUnavailable, match=r"MUJOCO_GL=glfw .*MUJOCO_GL=egl .*MUJOCO_GL=osmesa"):
        env.render()
    assert main(["scenes", "--out", str(tmp_path / "scenes")]) == 1
    err = capsys.readouterr().err
    assert "perch-gym scenes: error: cannot render offscreen with MUJOCO_GL=glfw" in err
    assert "Traceback" not in err


def test_the_benchmark_notes_a_video_it_could_not_make():
    from perch_gym.baselines.benchmark.report import _notes, _video_errors

    episodes = [
        {"task": {"policy": "scripted", "kind": "video"}, "result": None,
         "error": "RenderingUnavailable: cannot render offscreen with MUJOCO_GL=glfw (...)"},
        {"task": {"policy": "scripted", "kind": "nominal"}, "result": {}, "error": None},
    ]  # fmt: skip
    errors = _video_errors(episodes)
    assert errors == [{"policy": "scripted", "error": episodes[0]["error"]}]
    notes = _notes({"unavailable": [], "errors": [], "records": [], "video_errors": errors})
    assert notes == [f"scripted: no video ({episodes[0]['error']})"]
