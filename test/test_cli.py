"""The CLI's usage contract: exit codes and one-line reasons."""

from __future__ import annotations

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
