"""The ``fusionmot`` dispatcher: global options, unknown commands, per-command parsers."""

from __future__ import annotations

import argparse
import json
import re
import sys
import types
from pathlib import Path

import pytest

from fusionmot import cli


@pytest.fixture()
def fake_command(monkeypatch: pytest.MonkeyPatch) -> dict:
    """Register a throw-away sub-command whose run() records the parsed args."""
    seen: dict = {}
    mod = types.ModuleType("fusionmot_fake_cmd")

    def add_arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--n", type=int, default=1)

    def run(args: argparse.Namespace) -> int:
        seen["args"] = args
        return 3

    mod.add_arguments, mod.run = add_arguments, run
    monkeypatch.setitem(sys.modules, "fusionmot_fake_cmd", mod)
    monkeypatch.setitem(cli.COMMANDS, "fake", ("fusionmot_fake_cmd", "a test command"))
    return seen


def test_global_and_command_verbosity_add_up(fake_command: dict) -> None:
    assert cli.main(["-v", "fake", "-v", "--n", "5"]) == 3
    assert fake_command["args"].n == 5 and fake_command["args"].verbose == 2


def test_no_command_prints_help_and_returns_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_unknown_command_and_option_are_usage_errors(fake_command: dict) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["nope"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        cli.main(["fake", "--bogus"])
    assert exc.value.code == 2 and "args" not in fake_command


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_registered_command_builds_its_parser(command: str) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0


def test_bad_input_is_one_line_and_status_2(monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """A command's ValueError (bad option or config value) is printed as one line, no
    traceback; with -vv it propagates for debugging."""
    mod = types.ModuleType("fusionmot_bad_cmd")
    mod.add_arguments = lambda parser: None

    def run(args: argparse.Namespace) -> int:
        raise ValueError("EvalConfig.frames must be >= 1, got 0")

    mod.run = run
    monkeypatch.setitem(sys.modules, "fusionmot_bad_cmd", mod)
    monkeypatch.setitem(cli.COMMANDS, "bad", ("fusionmot_bad_cmd", "fails"))
    assert cli.main(["bad"]) == 2
    err = capsys.readouterr().err
    assert err == "fusionmot bad: error: EvalConfig.frames must be >= 1, got 0\n"
    with pytest.raises(ValueError, match="frames must be"):
        cli.main(["-vv", "bad"])


def test_an_output_folder_that_cannot_be_made_is_one_line_and_status_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """NotADirectoryError (an OSError) used to escape as a traceback with status 1."""
    assert cli.main(["demo", "--camera", "noise", "--out", "/dev/null/report"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fusionmot demo: error: ") and "/dev/null/report" in err
    assert err.count("\n") == 1


def test_eval_detector_refuses_zero_threads(capsys: pytest.CaptureFixture[str]) -> None:
    """torch.set_num_threads(0) raised a RuntimeError: now a one-line error."""
    assert cli.main(["eval-detector", "--threads", "0", "--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert err == "fusionmot eval-detector: error: --threads must be >= 1, got 0\n"


def test_eval_detector_records_its_precision_and_refuses_an_unknown_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from fusionmot.camera import MonoDetector

    configs = []
    real = MonoDetector.pretrained.__func__  # type: ignore[attr-defined]

    def spy(cls, config=None):  # type: ignore[no-untyped-def]
        configs.append(config)
        return real(cls, config)

    monkeypatch.setattr(MonoDetector, "pretrained", classmethod(spy))
    out = tmp_path / "rep.json"
    args = ["eval-detector", "--frames", "1", "--precision", "bfloat16", "--json", str(out)]
    assert cli.main(args) == 0
    assert json.loads(out.read_text())["detector"]["precision"] == "bfloat16"
    assert configs[-1].precision == "bfloat16"  # the detector ran with it
    assert cli.main(["eval-detector", "--frames", "1", "--json", str(out)]) == 0
    assert configs[-1].precision == "float32"  # the default
    assert configs[-1].refine_depth is False
    assert json.loads(out.read_text())["detector"]["refiner"] is None
    assert cli.main(["eval-detector", "--frames", "1", "--refine-depth", "--json", str(out)]) == 0
    assert configs[-1].refine_depth is True
    assert json.loads(out.read_text())["detector"]["refiner"] == "shipped"
    with pytest.raises(SystemExit) as exc:
        cli.main(["eval-detector", "--frames", "1", "--precision", "float16"])
    assert exc.value.code == 2
    assert "invalid choice: 'float16'" in capsys.readouterr().err


def test_version_prints_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    import fusionmot

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"fusionmot {fusionmot.__version__}\n"


def _option_entries(help_text: str) -> dict[str, str]:
    """Option string -> its whole help entry (wrapped lines joined, whitespace collapsed)."""
    entries: dict[str, str] = {}
    keys: list[str] = []
    lines: list[str] = []

    def flush() -> None:
        for key in keys:
            entries[key] = " ".join(" ".join(lines).split())

    for line in help_text.splitlines():
        if line.startswith("  -"):
            flush()
            invocation = re.split(r"\s{2,}", line.strip())[0]  # "-v, --verbose" / "--n N"
            keys = [tok.rstrip(",") for tok in invocation.split() if tok.startswith("-")]
            lines = [line]
        elif line.startswith("   ") and keys:
            lines.append(line)
        else:
            flush()
            keys, lines = [], []
    flush()
    return entries


def test_help_formatter_appends_only_informative_defaults() -> None:
    parser = argparse.ArgumentParser(formatter_class=cli.HelpFormatter)
    parser.add_argument("--n", type=int, default=3, help="a count")
    parser.add_argument("--name", default=None, help="a name; none when not given")
    parser.add_argument("--flag", action="store_true", help="a switch")
    parser.add_argument("--said", default=5, help="already says it (default 5)")
    entries = _option_entries(parser.format_help())
    assert entries["--n"].endswith("a count (default: 3)")
    assert entries["--name"].endswith("a name; none when not given")
    assert entries["--flag"].endswith("a switch")
    assert entries["--said"].endswith("already says it (default 5)")


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_command_help_shows_its_defaults(command: str) -> None:
    """Every option whose default is a value (not None, not an off flag) states it."""
    parser = cli.command_parser(command)
    entries = _option_entries(parser.format_help())
    for action in parser._actions:  # the parser's own list; there is no public one
        if not action.option_strings or action.help == argparse.SUPPRESS:
            continue
        if action.default in (None, argparse.SUPPRESS) or action.default is False:
            continue
        entry = entries[action.option_strings[-1]]
        assert "default" in entry.lower(), f"{command} {action.option_strings}: {entry!r}"


def test_kitti_without_a_data_folder_names_the_flag_and_the_variable(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.delenv("FUSIONMOT_KITTI_DATA", raising=False)
    monkeypatch.chdir(tmp_path)  # the old default was a path relative to the working directory
    assert cli.main(["kitti", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fusionmot kitti: error: no KITTI data folder")
    assert "--data" in err and "FUSIONMOT_KITTI_DATA" in err and err.count("\n") == 1
    assert "FUSIONMOT_KITTI_DATA" in " ".join(cli.command_parser("kitti").format_help().split())


def test_kitti_reads_the_data_folder_from_the_environment(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """An empty folder from the variable gets as far as the missing split file; a folder that
    does not exist is named with the variable it came from; --data wins over the variable."""
    monkeypatch.setenv("FUSIONMOT_KITTI_DATA", str(tmp_path))
    assert cli.main(["kitti", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "seqmaps" / "train.seqmap") in err
    monkeypatch.setenv("FUSIONMOT_KITTI_DATA", str(tmp_path / "nope"))
    assert cli.main(["kitti", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "nope" in err and "does not exist" in err and "FUSIONMOT_KITTI_DATA" in err
    other = tmp_path / "other"
    other.mkdir()
    assert cli.main(["kitti", "--data", str(other), "--out", str(tmp_path / "out")]) == 2
    assert str(other / "seqmaps" / "train.seqmap") in capsys.readouterr().err
