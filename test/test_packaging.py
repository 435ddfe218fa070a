"""The wheel: what it holds, and that ``gnc-replay`` works from it outside the checkout.

The wheel is built from a copy of the files that make it (``pyproject.toml``, ``README.md``,
``src/``, ``config/``), so the checkout gets no ``build/`` and no stale ``build/lib`` file
reaches the wheel. It is installed with ``pip install --target`` and run with that directory
alone on ``PYTHONPATH``: the shared venv's interpreter supplies rclpy and gnc_msgs, and the
editable install's ``src`` path, which comes after it on ``sys.path``, cannot shadow a
regular package that is found first (``test_the_installed_package_is_the_wheel`` checks).
Commands run from a directory outside the checkout with no ``GNC_REPLAY_*`` variable set.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "me_maneuver_otm480"

_can_build = importlib.util.find_spec("setuptools") is not None and (
    importlib.util.find_spec("wheel") is not None
    or importlib.util.find_spec("setuptools.command.bdist_wheel") is not None
)
pytestmark = [
    pytest.mark.skipif(not _can_build, reason="setuptools and wheel are needed to build a wheel"),
    pytest.mark.timeout(300),
]


def _pip(*args: str, cwd: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, f"pip {' '.join(args)} failed:\n{done.stdout}\n{done.stderr}"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tree = tmp_path_factory.mktemp("tree")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, tree / name)
    junk = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in ("src", "config"):
        shutil.copytree(REPO / name, tree / name, symlinks=True, ignore=junk)
    dist = tmp_path_factory.mktemp("dist")
    _pip("wheel", "--no-deps", "--no-build-isolation", "--no-index", ".", "-w", str(dist), cwd=tree)
    (found,) = dist.glob("gnc_replay-*.whl")
    return found


@pytest.fixture(scope="module")
def site(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("site")
    _pip("install", "--no-deps", "--no-index", "--target", str(target), str(wheel), cwd=target)
    return target


@pytest.fixture(scope="module")
def outside(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("elsewhere")


def _run(site: Path, cwd: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GNC_REPLAY_")}
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)  # set by in-process runs of the checkout
    env["PYTHONPATH"] = str(site)
    return subprocess.run(
        list(argv), cwd=cwd, env=env, capture_output=True, text=True, check=False, timeout=240
    )


def _gnc_replay(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return _run(site, cwd, str(site / "bin" / "gnc-replay"), *args)


def test_the_wheel_holds_the_code_config_and_data(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    src = REPO / "src"
    expected = {p.relative_to(src).as_posix() for p in (src / "gnc_replay").rglob("*.py")}
    expected |= {
        f"gnc_replay/defaults/{p.relative_to(REPO / 'config').as_posix()}"
        for p in (REPO / "config").rglob("*")
        if p.is_file()
    }
    expected |= {
        p.relative_to(src).as_posix()
        for p in (src / "gnc_replay" / "nodes" / "dashboard" / "static").iterdir()
        if p.is_file()
    }
    expected |= {
        "gnc_replay/py.typed",
        "gnc_replay/data/naif0012.tls",
        "gnc_replay/defaults/fastdds_profiles.xml",
        "gnc_replay/defaults/foxglove_layout.json",
        "gnc_replay/defaults/scenarios/wheel_bias.yaml",
        "gnc_replay/defaults/ekf.yaml",
    }
    assert not expected - names, f"missing from the wheel: {sorted(expected - names)}"
    (entry_points,) = (n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "gnc-replay = gnc_replay.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_the_installed_package_is_the_wheel(site: Path, outside: Path) -> None:
    probe = (
        "import gnc_replay, gnc_replay.config as c\n"
        "print(gnc_replay.__file__); print(c.source_tree())\n"
        "for p in [*c.config_files(), *c.scenario_files(), c.config_file('fastdds_profiles.xml')]:"
        " print(p)\n"
    )
    done = _run(site, outside, sys.executable, "-c", probe)
    assert done.returncode == 0, done.stderr
    package, tree, *files = done.stdout.splitlines()
    assert Path(package).is_relative_to(site)
    assert tree == "None"
    assert len(files) > 20
    assert all(Path(f).is_relative_to(site / "gnc_replay" / "defaults") for f in files), files


def test_info_from_the_wheel(site: Path, outside: Path) -> None:
    done = _gnc_replay(site, outside, "info", str(BAG))
    assert done.returncode == 0, done.stderr
    assert "me_maneuver_otm480" in done.stdout


def test_simulate_a_packaged_scenario_from_the_wheel(site: Path, outside: Path) -> None:
    done = _gnc_replay(site, outside, "simulate", "wheel_bias", "-o", "sim/wheel_bias")
    assert done.returncode == 0, done.stderr
    assert "RWA-BIAS-490" in done.stdout
    assert (outside / "sim" / "wheel_bias" / "metadata.yaml").is_file()
    done = _gnc_replay(site, outside, "info", "sim/wheel_bias")
    assert done.returncode == 0, done.stderr


def test_run_without_a_bag_says_so_in_one_line(site: Path, outside: Path) -> None:
    done = _gnc_replay(site, outside, "run", "-o", "nobag")
    assert done.returncode != 0
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gnc-replay run: "), done.stderr


@pytest.mark.ros
@pytest.mark.slow
def test_run_a_shipped_bag_from_the_wheel(site: Path, outside: Path) -> None:
    done = _gnc_replay(site, outside, "run", str(BAG), "-o", "out")
    assert done.returncode == 0, done.stderr
    out = outside / "out" / BAG.name
    assert (out / "dv" / "dv_events.json").is_file()
    assert json.loads((outside / "out" / "summary.json").read_text())
    inputs = json.loads((out / "manifest.json").read_text())["inputs"]
    configs = [Path(p) for p in inputs if p.endswith(".yaml")]
    assert {p.name for p in configs} >= {"ekf.yaml", "delta_v.yaml", "cassini_propulsion.yaml"}
    assert all(p.is_relative_to(site) for p in configs), configs
