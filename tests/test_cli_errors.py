"""Every subcommand refuses a bad value before any work: exit 2, one line naming it, nothing written."""

from __future__ import annotations

import pytest

from perch_gym.cli import main

# (subcommand and its other arguments, the option that is bad, its bad values). Every
# numeric option gets the kinds of bad value a user types: out of range (negative, zero
# where zero is not allowed, too large), NaN, infinity and the wrong type.
NUMERIC = [
    ("benchmark", "--episodes", ["0", "-1", "nan", "inf", "x"]),
    ("benchmark", "--seed", ["-1", "nan", "x"]),
    ("benchmark", "--gust-seconds", ["0", "nan", "inf", "-5"]),
    ("benchmark", "--episode-seconds", ["0", "nan", "inf"]),
    ("benchmark", "--workers", ["0", "-1", "x"]),
    ("reproduce", "--seed", ["-1", "x"]),
    ("reproduce", "--gust-seconds", ["0", "nan", "inf", "-1"]),
    ("dataset", "--episodes", ["0", "-1", "x"]),
    ("dataset", "--seed", ["-1", "x"]),
    ("dataset", "--episode-seconds", ["0", "nan", "inf"]),
    ("demo", "--incline", ["-1", "181", "nan", "inf", "x"]),
    ("demo", "--seconds", ["0", "nan", "inf"]),
    ("demo", "--seed", ["-1", "x"]),
    ("demo", "--width", ["0", "-1", "64.5", "x"]),
    ("perf", "--steps", ["0", "-1", "x"]),
    ("perf", "--repeats", ["0", "x"]),
    ("perf", "--plan-repeats", ["0", "x"]),
    ("calibrate", "--gap-mm", ["0", "-1", "nan", "inf", "x"]),
    ("calibrate", "--curve-step", ["-1", "nan", "inf", "x"]),
    ("design", "--gaps-mm", ["0", "nan", "inf", "x"]),
    ("design", "--inclines", ["-1", "nan", "x"]),
    ("design", "--touch-speed", ["0", "nan", "inf"]),
    ("scenes", "--width", ["0", "-5", "x"]),
    ("scenes", "--height", ["0", "x"]),
    ("train", "--timesteps", ["0", "-1", "nan", "inf", "x"]),
    ("train", "--n-envs", ["0", "-1", "x"]),
    ("train", "--seed", ["-1", "x"]),
    ("train", "--checkpoint-every", ["0", "-1"]),
    ("train", "--eval-episodes", ["0", "x"]),
    ("train", "--threads", ["0", "-1", "x", "1,2,3"]),
    ("train", "--env-kwargs", ["[1]", "null", "1", '{"nope": 1}', '{"incline_deg": "x"}', "{bad"]),
    ("imitate", "--rounds", ["-1", "x"]),
    ("imitate", "--seed", ["-1", "x"]),
    ("imitate", "--expert-episodes", ["0", "-1"]),
    ("imitate", "--perched-weight", ["0", "nan", "inf"]),
    ("imitate", "--env-kwargs", ["[1]", "null", "{bad"]),
]
MISSING_PATHS = [
    ("train", "--hyperparams"),
    ("train", "--init-from"),
    ("train", "--demonstrations"),
    ("imitate", "--hyperparams"),
    ("calibrate", "--data"),
]  # benchmark --policies: a missing file is reported in results.json beside the others (test_benchmark)
# What each subcommand needs besides the value under test; dataset writes into Minari's folder, not --out.
REQUIRED = {"dataset": ["--inclines", "0", "--dataset-id", "perch_gym/cli-test-v0", "--episodes", "1"]}
COMMANDS_WITH_OUT = ["benchmark", "reproduce", "demo", "perf", "plan", "calibrate", "design", "scenes",
                     "train", "imitate", "curves"]  # fmt: skip


def refused(argv, capsys, out):
    """Run ``perch-gym argv``; check exit 2, one message line and no traceback, nothing under ``out``."""
    try:
        status = main(argv)
    except SystemExit as exit_:  # argparse's own refusal (a wrong type): also exit 2
        status = exit_.code
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    message = [line for line in err.strip().splitlines() if "error" in line]
    assert len(message) == 1, err
    assert not out.exists() or not any(out.iterdir()), f"{argv} wrote {list(out.iterdir())}"
    return message[0]


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [(c, o, v) for c, o, values in NUMERIC for v in values],
)
def test_a_bad_number_is_refused_by_name(command, option, value, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out))  # where dataset would write
    argv = [command, *REQUIRED.get(command, []), f"{option}={value}"]  # the last --episodes wins
    message = refused(argv + ([] if command == "dataset" else ["--out", str(out)]), capsys, out)
    assert option in message


@pytest.mark.parametrize(("command", "option"), MISSING_PATHS)
def test_a_missing_path_is_refused_by_name(command, option, tmp_path, capsys):
    out = tmp_path / "out"
    message = refused([command, option, str(tmp_path / "nowhere.file"), "--out", str(out)], capsys, out)
    assert "nowhere" in message


@pytest.mark.parametrize("command", COMMANDS_WITH_OUT)
def test_a_file_or_an_empty_path_as_out_is_refused_before_any_work(command, tmp_path, capsys):
    extra = [str(tmp_path)] if command == "curves" else []
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    assert "--out" in refused([command, *extra, "--out", str(a_file)], capsys, tmp_path / "unused")
    assert a_file.read_text() == "not a folder"
    assert "--out" in refused([command, *extra, "--out", ""], capsys, tmp_path / "unused")


def test_curves_and_convert_name_a_missing_input(tmp_path, capsys):
    out = tmp_path / "out"
    assert "progress.csv" in refused(["curves", str(tmp_path / "no_run"), "--out", str(out)], capsys, out)
    message = refused(["convert-normalisation", str(tmp_path / "x.vecnormalize.pkl")], capsys, out)
    assert "x.vecnormalize.pkl" in message


def _subcommands():
    import argparse

    from perch_gym.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("command", sorted(_subcommands()))
def test_every_option_has_help_and_help_shows_the_defaults(command):
    import argparse

    parser = _subcommands()[command]
    missing = [a.dest for a in parser._actions if not a.help and not isinstance(a, argparse._HelpAction)]
    assert missing == []
    text = " ".join(parser.format_help().split())
    assert "(default: None)" not in text
    for action in parser._actions:
        if action.default in (None, False, argparse.SUPPRESS) or "default" in action.help:
            continue
        if isinstance(action.const, bool) and action.nargs == 0:  # a store_false flag: off unless given
            assert f"{' '.join(action.help.split())} (default: off)" in text, action.dest
        else:
            assert f"(default: {action.default})" in text, action.dest


@pytest.mark.parametrize(
    "argv",
    [
        ["benchmark", "--policies", ""],
        ["reproduce", "--gust-turbulence", "2", "10"],
        ["reproduce", "--gust-turbulence", "0.1", "nan"],
        ["train", "--curriculum", ""],
        ["imitate", "--env", "abc"],
        ["imitate", "--dataset", "nope/none-v0"],
    ],
    ids=lambda argv: " ".join(argv) or "empty",
)
def test_the_values_that_used_to_end_in_a_traceback(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    out = tmp_path / "out"
    message = refused([*argv, "--out", str(out)], capsys, out)
    assert argv[1] in message


def test_resume_refuses_a_run_json_that_is_not_a_saved_run(tmp_path, capsys):
    for text in ('{"args": {}}', "[]", "{bad"):
        out = tmp_path / "run"
        out.mkdir(exist_ok=True)
        (out / "run.json").write_text(text)
        assert "run.json" in refused(["train", "--resume", "--out", str(out)], capsys, tmp_path / "none")


def test_init_from_a_pickled_state_dict_is_refused_without_running_it(tmp_path, capsys):
    import pickle
    import zipfile

    from perch_gym.policies import POLICY_DIR

    class Payload:
        def __reduce__(self):
            return (exec, (f"open({str(tmp_path / 'ran')!r}, 'w').write('ran')",))

    source, spoilt = POLICY_DIR / "ppo_PerchCeiling-v0.zip", tmp_path / "spoilt.zip"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(spoilt, "w") as zout:
        for name in zin.namelist():
            data = pickle.dumps({"w": Payload()}) if name == "policy.pth" else zin.read(name)
            zout.writestr(name, data)
    out = tmp_path / "out"
    message = refused(["train", "--init-from", str(spoilt), "--out", str(out)], capsys, out)
    assert "policy.pth is not a plain PyTorch state dict" in message and "weights_only=False" not in message
    assert not (tmp_path / "ran").exists()
