"""The perch-gym command line: each subcommand runs and writes what it says."""

import argparse
import json
import subprocess
import sys

import imageio.v2 as imageio
import pytest

from perch_gym import cli
from perch_gym.cli import build_parser, main
from perch_gym.params import PowerParams


def subcommands() -> dict[str, str]:
    """Every subcommand the parser defines, with its help line (read from the parser, not typed here)."""
    (action,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return {choice.dest: choice.help for choice in action._choices_actions}


def test_help_lists_every_subcommand(capsys):
    commands = subcommands()
    # Every cmd_* function of perch_gym/cli.py is reachable as a subcommand of its name.
    assert {name[4:].replace("_", "-") for name in vars(cli) if name.startswith("cmd_")} == set(commands)
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = "".join(capsys.readouterr().out.split())  # argparse wraps (and hyphen-breaks) the help lines
    for command, help_line in commands.items():
        assert help_line and command + "".join(help_line.split()) in out, command


@pytest.mark.parametrize("command", sorted(subcommands()))
def test_every_subcommand_has_its_own_help(capsys, command):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: perch-gym {command}")


def test_demo_writes_results_and_video(tmp_path):
    video = tmp_path / "demo.mp4"
    code = main(
        [
            "demo",
            "--incline",
            "0",
            "--seconds",
            "1.5",
            "--video",
            str(video),
            "--width",
            "96",
            "--height",
            "64",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    result = json.loads((tmp_path / "demo.json").read_text())
    assert result["crashed"] is False and result["seconds_flown"] == pytest.approx(1.5, abs=0.011)
    hover_w = PowerParams().hover_power_target_w  # the nominal vehicle's free-air hover power
    assert abs(result["mean_power_w"] - hover_w) < 0.05 * hover_w  # hovering most of the time
    assert (tmp_path / "demo.md").read_text().startswith("| quantity")
    assert (tmp_path / "demo.png").stat().st_size > 1000
    frames = imageio.mimread(str(video))
    assert len(frames) >= 70 and frames[0].shape == (64, 96, 3)  # 50 fps for 1.5 s


def test_scenes_and_plan_write_pngs(tmp_path):
    assert main(["scenes", "--out", str(tmp_path), "--width", "64", "--height", "48"]) == 0
    assert {p.name for p in tmp_path.glob("scene*.png")} == {
        "scenes.png",
        "scene_ceiling.png",
        "scene_wall.png",
        "scene_ground.png",
    }
    assert main(["plan", "--out", str(tmp_path / "plan")]) == 0
    assert len(list((tmp_path / "plan").glob("*.png"))) == 3


def test_python_dash_m_entry_point():
    done = subprocess.run(
        [sys.executable, "-m", "perch_gym", "demo", "--help"], capture_output=True, text=True
    )
    assert done.returncode == 0 and "--incline" in done.stdout


@pytest.mark.slow
def test_perf_runs_and_reports_ratios(tmp_path):
    assert (
        main(["perf", "--steps", "300", "--repeats", "1", "--plan-repeats", "2", "--out", str(tmp_path)]) == 0
    )
    result = json.loads((tmp_path / "perf.json").read_text())
    assert result["raw_mj_step_per_s"] > 0 and result["sim_over_raw"] > 0
    assert set(result["env_steps_per_s"]) == {"rates", "attitude", "motors"}
    assert result["interpreted_sim_steps_per_s"] > 0  # a rate, not an order: timings move under load
    assert set(result["planning_ms"]) == {"wall_90", "slope_45", "slope_135"}
    assert result["mpc_ms"]["cycles"] > 50 and 0 < result["mpc_ms"]["median_ms"] <= result["mpc_ms"]["max_ms"]
    assert set(result["batched_steps_per_s"]["1"]) == {"1", "4", "16", "64"}
    assert all(rate > 0 for rates in result["batched_steps_per_s"].values() for rate in rates.values())
    assert result["ppo_8_envs_steps_per_s"]["batched"] > 0 and result["ppo_8_envs_steps_per_s"]["dummy"] > 0
    loops = result["batched_loop_one_thread"]
    assert set(loops) == {"16", "64"} and all(r["serial"] > 0 and r["parallel"] > 0 for r in loops.values())
    assert "PerchVectorEnv" in (tmp_path / "perf.md").read_text()


def test_perf_outputs_from_results(tmp_path):
    """perf.write_perf_outputs writes the table and plot of a results dict (no benchmark run)."""
    from perch_gym.tools import perf

    results = {
        "raw_mj_step_per_s": 40000.0,
        "substeps": 5,
        "sim_steps_per_s": 30000.0,
        "sim_over_raw": 0.75,
        "interpreted_sim_steps_per_s": 4000.0,
        "env_steps_per_s": {"rates": 18100.0, "attitude": 18000.0, "motors": 17000.0},
        "vector_async_2_workers_steps_per_s": 3600.0,
        "vector_sync_2_envs_steps_per_s": 10000.0,
        "sb3_subproc_2_workers_steps_per_s": None,
        "planning_ms": "unavailable: test",
        # mpc_timings' keys: the MPC's solve time is reported here (test_mpc.py times nothing).
        "mpc_ms": {"cycles": 412, "median_ms": 0.61, "p99_ms": 1.9, "max_ms": 2.75, "infeasible_cycles": 3},
    }
    paths = perf.write_perf_outputs(results, tmp_path)
    assert [p.name for p in paths] == ["perf.json", "perf.md", "perf.png"]
    table = (tmp_path / "perf.md").read_text()
    assert table == perf.perf_table(results)
    # no column divides by a peer's rate from another day
    assert table.splitlines()[0].split("|")[1:-1] == [" what ", " steps/s ", " / raw physics "]
    assert "| env step, rates | 1.81e+04 | 0.4525 |" in table
    assert "SB3" not in table and "MINCO" not in table
    assert "Perching MPC solve time per cycle, closed loop (ms)" in table
    assert "| 412 | 0.61 | 1.9 | 2.75 | 3 |" in table
    assert json.loads((tmp_path / "perf.json").read_text()) == results
    assert (tmp_path / "perf.png").stat().st_size > 1000
