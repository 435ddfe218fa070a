"""The numerical core never imports rclpy or any message module, and reads no file."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "src" / "gnc_replay" / "core"
ROS = (
    "rclpy",
    "gnc_msgs",
    "std_msgs",
    "geometry_msgs",
    "builtin_interfaces",
    "diagnostic_msgs",
    "rosgraph_msgs",
    "sensor_msgs",
)
FORBIDDEN = (
    *ROS,
    "gnc_replay.nodes",
    "gnc_replay.io",
    "gnc_replay.sim",
    "gnc_replay.config",
    "gnc_replay.params",
    # files and the environment are the callers' business (gnc_replay.config, io/)
    "os",
    "pathlib",
    "yaml",
    "io",
    "shutil",
    "tempfile",
)


def test_core_sources_name_no_ros_module() -> None:
    offenders = []
    for path in sorted(CORE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if _forbidden(n)]
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "open":
                offenders.append(f"{path.name}:{node.lineno}: open()")
    assert not offenders, offenders
    assert len(list(CORE.glob("*.py"))) >= 3


def _forbidden(module: str) -> bool:
    return any(module == f or module.startswith(f + ".") for f in FORBIDDEN)


def test_importing_all_of_core_loads_no_ros_module() -> None:
    modules = sorted(
        ".".join(p.relative_to(CORE).with_suffix("").parts)
        for p in CORE.rglob("*.py")
        if p.stem != "__init__"
    )
    assert {"dv.events", "mekf.filter", "reacq.pipeline", "spec"} <= set(modules)
    code = (
        "import sys\n"
        + "".join(f"import gnc_replay.core.{m}\n" for m in modules)
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        + repr(ROS)
        + ")\nprint(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout
