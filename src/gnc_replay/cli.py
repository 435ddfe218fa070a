"""``gnc-replay``: one command, many verbs.

Exit codes (the same for every verb):

====  ==============================================================================
0     all products from clean input
1     nothing useful could be produced
2     usage error (bad arguments, unknown verb)
3     products written, but the input was damaged or partial (what was skipped is listed)
129   ``run``/``play`` stopped by SIGHUP (130: SIGINT, 143: SIGTERM); products so far, partial
====  ==============================================================================

Every failure prints a one-line reason on stderr. Each verb is a module of
:mod:`gnc_replay.verbs`, imported only when used, so ``gnc-replay dv-accuracy`` never loads
rclpy.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from gnc_replay import __version__
from gnc_replay.errors import ConfigError, GncReplayError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_PARTIAL = 3


@dataclass(frozen=True)
class Verb:
    """A CLI verb: ``gnc_replay.verbs.<module>``, whose ``add_arguments(parser)`` declares
    its arguments and whose ``main(args)`` does the work and returns an exit code."""

    name: str
    module: str
    help: str


VERBS: tuple[Verb, ...] = (
    Verb("run", "run", "replay bags through the whole graph and write the products"),
    Verb("play", "play", "replay bags like ros2 bag play"),
    Verb("batch", "batch", "replay many bags in parallel on Dask, one run per bag"),
    Verb("mission", "mission", "a finished batch's mission step alone, serially (IRU refits)"),
    Verb("node", "node", "start one node alone (the ros2 run stand-in)"),
    Verb("simulate", "simulate", "write a bag with simulated telemetry and truth from a scenario"),
    Verb("make-bags", "make_bags", "regenerate the shipped bags bit for bit"),
    Verb("info", "info", "print what ros2 bag info would (duration, topics, types, counts)"),
    Verb("import", "import_", "turn a telemetry CSV table into a bag"),
    Verb("import-ck", "import_ck", "turn a SPICE C-kernel's attitude records into a bag"),
    Verb("dashboard", "dashboard", "serve a finished run's products on the dashboard page"),
    Verb("export", "export", "write a bag's telemetry and truth as a CSV table (import's layout)"),
    Verb("dv-accuracy", "dv_accuracy", "telemetry dV accuracy, Roth eq. 4-5"),
    Verb(
        "dv-calibrate-thrust",
        "dv_calibrate_thrust",
        "solve Roth eq. 1 for thrust from known dV events",
    ),
    Verb("gates-fit", "gates_fit", "Goodson's weighted maximum-likelihood Gates-model fit"),
    Verb(
        "dv-export", "dv_export", "export dV events as a small-forces file for orbit determination"
    ),
)


def _load(verb: Verb, attr: str) -> Callable[..., object]:
    """``gnc_replay.verbs.<verb.module>.<attr>`` (``add_arguments`` or ``main``)."""
    module_name = f"gnc_replay.verbs.{verb.module}"
    try:
        fn = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"verb '{verb.name}' is not available: {exc}") from exc
    if not callable(fn):
        raise ConfigError(f"verb '{verb.name}': {module_name}.{attr} is not callable")
    return fn  # type: ignore[no-any-return]


#: Verbs that start one ROS context: what follows ``--ros-args`` goes to ROS, unparsed.
ROS_TAIL_VERBS = frozenset({"node", "play"})
#: ``run`` takes ROS's own ``-p node:name:=value`` itself: a ``--ros-args`` before it is
#: accepted (as ROS writes it) and dropped.
ROS_ARGS = "--ros-args"


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; only the selected verb's module is imported.

    Every verb's parser comes from here, so every verb (one added later too) is parsed the
    same strict way by :func:`main`: an option it does not declare is a usage error, and so
    is a prefix of one it does (``--dash`` is not ``--dashboard``: an abbreviation would change
    meaning when a longer option is added).
    """
    parser = argparse.ArgumentParser(
        prog="gnc-replay",
        description="Replay recorded spacecraft GNC telemetry and reconstruct what it did.",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"gnc_replay {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for verb in VERBS:
        p = sub.add_parser(verb.name, help=verb.help, description=verb.help, allow_abbrev=False)
        if verb.name == selected:
            _load(verb, "add_arguments")(p)
    return parser


def existing_file(text: str) -> Path:
    """An input file that must exist (argparse type): a missing one is a usage error, exit 2."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(
            f"no such file: {text}" if not path.exists() else f"not a file: {text}"
        )
    return path


def split_ros_args(verb: str, argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``argv`` as (what the verb's parser parses, what goes to ROS).

    For ``node`` and ``play`` everything from ``--ros-args`` on goes to ROS; ``run`` drops a
    ``--ros-args`` (its ``-p`` is its own); any other verb parses everything, so a
    ``--ros-args`` there is an unknown option.
    """
    args = list(argv)
    if verb in ROS_TAIL_VERBS and ROS_ARGS in args:
        k = args.index(ROS_ARGS)
        return args[:k], args[k:]
    if verb == "run":
        return [a for a in args if a != ROS_ARGS], []
    return args, []


def _unknown_verb(selected: str) -> str:
    """The line for an unknown verb, with the closest verbs' names when some are close."""
    close = difflib.get_close_matches(selected, [v.name for v in VERBS], n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return f"gnc-replay: unknown verb '{selected}'{hint} (see gnc-replay --help)"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``gnc-replay``; returns the exit code."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    names = {v.name: v for v in VERBS}
    selected = next((a for a in args_list if not a.startswith("-")), None)
    verb = names.get(selected) if selected else None
    try:
        parser = build_parser(verb.name if verb else None)
    except GncReplayError as exc:
        print(f"gnc-replay: {exc}", file=sys.stderr)
        return EXIT_FAILED
    if verb is None:
        if selected is None and args_list:
            try:
                parser.parse_args(args_list)
            except SystemExit as exc:
                return EXIT_OK if exc.code == 0 else EXIT_USAGE
        if selected is not None:
            print(_unknown_verb(selected), file=sys.stderr)
            return EXIT_USAGE
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        mine, ros = split_ros_args(verb.name, args_list)
        args, extra = parser.parse_known_args(mine)
        args.ros_args = ros
    except SystemExit as exc:
        return EXIT_OK if exc.code == 0 else EXIT_USAGE
    if extra:  # strict: an undeclared option is exit 2, in one line naming the verb
        print(f"gnc-replay {verb.name}: unrecognized arguments: {' '.join(extra)}", file=sys.stderr)
        return EXIT_USAGE
    try:
        code = _load(verb, "main")(args)
    except KeyboardInterrupt:
        print("gnc-replay: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except GncReplayError as exc:
        print(f"gnc-replay {verb.name}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    return int(code) if isinstance(code, int) else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
