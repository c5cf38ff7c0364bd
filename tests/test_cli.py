"""The ``fusionmot`` dispatcher: global options, unknown commands, per-command parsers."""

from __future__ import annotations

import argparse
import json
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
