"""Where configuration files come from: the packaged defaults and the user's overrides.

The defaults are the repository's top-level ``config/`` directory. It ships inside the
package as ``gnc_replay/defaults`` (in the source tree a symlink to ``../../config``, in a
wheel real files) and is found through :mod:`importlib.resources`, so a checkout on
``PYTHONPATH``, an editable install and a wheel all read the same files. Paths are
resolved: in a checkout they name ``config/`` itself.

``$GNC_REPLAY_CONFIG`` names a directory of overrides laid out like ``config/``: a file there
wins over the default of the same name (``scenarios/<name>.yaml`` included); every other
file comes from the defaults. See ``docs/packaging.md``.
"""

from __future__ import annotations

import atexit
import contextlib
import fnmatch
import functools
import os
from importlib import resources
from importlib.abc import Traversable
from pathlib import Path
from typing import Any

import yaml

from gnc_replay.errors import ConfigError

#: Environment variable naming the user's override directory.
ENV = "GNC_REPLAY_CONFIG"
#: Package resource directory holding the defaults (the top-level ``config/``).
DEFAULTS = "defaults"
#: Subdirectory of the scenario files.
SCENARIOS = "scenarios"

_extracted = contextlib.ExitStack()  # resources copied out of a zip live until exit
atexit.register(_extracted.close)


def override_directory() -> Path | None:
    """The directory named by ``$GNC_REPLAY_CONFIG``, or None when it is unset or empty."""
    value = os.environ.get(ENV, "")
    return Path(value) if value else None


def _defaults() -> Traversable:
    return resources.files("gnc_replay") / DEFAULTS


@functools.cache
def _default_file(name: str) -> Path | None:
    resource = _defaults().joinpath(*name.split("/"))
    if not resource.is_file():
        return None
    return _extracted.enter_context(resources.as_file(resource)).resolve()


def defaults_directory() -> Path:
    """The packaged defaults as a filesystem directory.

    Raises:
        ConfigError: when the package was installed without them (a broken wheel).
    """
    root = _defaults()
    if not isinstance(root, Path) or not root.is_dir():
        raise ConfigError(f"gnc_replay's packaged configuration ({root}) is missing")
    return root.resolve()


def config_file(name: str) -> Path:
    """The effective file ``name`` (relative, ``/``-separated): the user's, else the default.

    Raises:
        ConfigError: when neither the override directory nor the defaults hold it.
    """
    override = override_directory()
    if override is not None and (override / name).is_file():
        return override / name
    found = _default_file(name)
    if found is None:
        where = f"${ENV} ({override}) or " if override is not None else ""
        raise ConfigError(f"no configuration file {name} in {where}the packaged defaults")
    return found


def read_yaml(path: Path) -> dict[str, Any]:
    """Load the YAML mapping in ``path``.

    Raises:
        ConfigError: when the file is missing, malformed or not a mapping.
    """
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path} is not a YAML mapping")
    return data


def load_yaml(name: str) -> dict[str, Any]:
    """Load the effective configuration file ``name`` (a YAML mapping).

    Raises:
        ConfigError: when it is missing, malformed or not a mapping.
    """
    return read_yaml(config_file(name))


def _overlay(subdir: str, pattern: str) -> list[Path]:
    names = {p.name for p in _listing(_defaults(), subdir) if fnmatch.fnmatch(p.name, pattern)}
    override = override_directory()
    if override is not None:
        names.update(p.name for p in (override / subdir).glob(pattern) if p.is_file())
    prefix = f"{subdir}/" if subdir else ""
    return [config_file(prefix + name) for name in sorted(names)]


def _listing(root: Traversable, subdir: str) -> list[Traversable]:
    folder = root.joinpath(subdir) if subdir else root
    return [p for p in folder.iterdir() if p.is_file()] if folder.is_dir() else []


def config_files() -> list[Path]:
    """The effective top-level ``*.yaml`` files (defaults overlaid by the user's), by name.

    These are the files a run reads its parameters from; the run manifest lists them.
    """
    return _overlay("", "*.yaml")


def scenario_file(name: str) -> Path:
    """The effective ``scenarios/<name>.yaml`` (``name`` without the suffix).

    Raises:
        ConfigError: when no such scenario exists.
    """
    return config_file(f"{SCENARIOS}/{name}.yaml")


def scenario_files() -> list[Path]:
    """Every effective scenario file (defaults overlaid by the user's), by name."""
    return _overlay(SCENARIOS, "*.yaml")


def source_tree() -> Path | None:
    """The checkout this package runs from (holding ``pyproject.toml``, ``bags/``, ``msg/``),
    or None for an installed wheel, which ships none of them."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "pyproject.toml").is_file() and (root / "src").is_dir() else None
