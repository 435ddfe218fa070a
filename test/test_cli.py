"""The CLI's usage contract: exit codes and one-line reasons."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnc_replay import cli


def test_no_verb_is_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == cli.EXIT_USAGE
    assert "VERB" in capsys.readouterr().err


def test_unknown_verb(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["frobnicate"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown verb 'frobnicate'" in err


def test_version() -> None:
    assert cli.main(["--version"]) == cli.EXIT_OK


def test_every_verb_is_listed_in_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["--help"])
    out = capsys.readouterr().out
    for verb in cli.VERBS:
        assert verb.name in out


def test_run_refuses_an_unwritable_output_before_replaying(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    bag = Path(__file__).resolve().parents[1] / "bags" / "rev283_group_d"
    assert cli.main(["run", str(bag), "-o", str(blocker / "out")]) == cli.EXIT_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not writable" in err[0] and str(blocker) in err[0]


def test_run_names_a_missing_bag(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert cli.main(["run", str(tmp_path / "nope"), "-o", str(tmp_path / "o")]) == 1
    assert "no such bag" in capsys.readouterr().err
