#!/usr/bin/env bash
# Set up gnc_replay from nothing: .venv with pinned ROS 2 Jazzy wheels and dependencies,
# the interfaces built from msg/ into the venv (gnc_msgs, and rosbag2_interfaces where the
# environment has none), and the package itself.
# Idempotent: each step leaves a stamp and is skipped while its inputs are unchanged.
set -euo pipefail

top=$(cd "$(dirname "$0")/.." && pwd)
cd "$top"
venv=${VENV:-$top/.venv}
stamps=$venv/.gnc_replay
started=$(date +%s)

say() { printf '[setup] %s\n' "$*" >&2; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }
need() { command -v "$1" >/dev/null 2>&1 || die "'$1' not found: $2"; }
fresh() {  # fresh STAMP INPUT...: true when STAMP exists and is newer than every input
  local stamp=$stamps/$1; shift
  [ -f "$stamp" ] || return 1
  [ -z "$(find "$@" -newer "$stamp" -print -quit 2>/dev/null)" ]
}

python=${PYTHON:-python3.11}
command -v "$python" >/dev/null 2>&1 || python=python3
need "$python" "install Python 3.11 (the ROS 2 Jazzy wheels are cp311 only)"
pyver=$("$python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
[ "$pyver" = "3.11" ] || die "Python 3.11 is required (the ROS 2 Jazzy wheels are cp311), found $pyver at $(command -v "$python"); set PYTHON=/path/to/python3.11"
need cmake "install cmake >= 3.16 (Debian: apt-get install cmake) to build the interfaces in msg/"
need make "install make (Debian: apt-get install make)"
need cc "install a C compiler (Debian: apt-get install build-essential)"
need c++ "install a C++ compiler (Debian: apt-get install build-essential)"

if [ ! -x "$venv/bin/python" ]; then
  say "creating $venv with $("$python" --version)"
  "$python" -m venv "$venv" || die "could not create $venv (Debian: apt-get install python3.11-venv)"
fi
mkdir -p "$stamps"
vpy=$venv/bin/python

if fresh deps requirements.txt constraints.txt; then
  say "dependencies: up to date"
else
  say "dependencies: installing pinned packages (constraints.txt) ..."
  "$vpy" -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt \
    || die "pip install failed; see the messages above"
  "$vpy" -m pip check >/dev/null || die "installed packages are inconsistent: $("$vpy" -m pip check)"
  touch "$stamps/deps"; rm -f "$stamps/msgs" "$stamps/rosbag2_interfaces"
fi

# The wheels were built under /opt/python/cp311-cp311; their exported CMake files still name
# that prefix for the Python and numpy include directories. Point them at this venv's own.
py_inc=$("$vpy" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_inc=$("$vpy" -c 'import numpy; print(numpy.get_include())')
site=$("$vpy" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
mapfile -t stale < <(grep -rl '/opt/python/cp311-cp311' "$venv"/share/*/cmake 2>/dev/null || true)
if [ ${#stale[@]} -gt 0 ]; then
  say "cmake exports: rewriting the wheels' build prefix in ${#stale[@]} files"
  sed -i \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_inc#g" \
    -e "s#/opt/python/cp311-cp311/include/python3.11#$py_inc#g" \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages#$site#g" \
    "${stale[@]}"
  ! grep -rqs '/opt/python/cp311-cp311' "$venv"/share/*/cmake \
    || die "cmake exports still name /opt/python/cp311-cp311: $(grep -rl '/opt/python/cp311-cp311' "$venv"/share/*/cmake | head -3)"
fi

build_interfaces() {  # build_interfaces NAME SOURCE_DIR: rosidl package -> the venv
  local name=$1 src=$2 build=$top/build/$1
  say "interfaces: building $name from ${src#"$top"/} into $venv ..."
  rm -rf "$build"; mkdir -p "$build"
  local log=$build/build.log
  if ! (cd "$build" && cmake "$src" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
          -DCMAKE_PREFIX_PATH="$venv" -DCMAKE_INSTALL_PREFIX="$venv" \
          -DPython3_EXECUTABLE="$vpy" -DPython3_FIND_VIRTUALENV=ONLY \
          -DAMENT_CMAKE_UNINSTALL_TARGET=OFF \
        && PATH="$venv/bin:$PATH" make -j"$(nproc)" install) >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    die "building $name failed (full log: $log)"
  fi
  "$vpy" -c "import $name.srv" 2>>"$log" || die "$name built but does not import (log: $log)"
}

# gnc_msgs is rooted at msg/ itself; msg/rosbag2_interfaces/ is a package of its own.
if fresh msgs msg/msg msg/srv msg/CMakeLists.txt msg/package.xml; then
  say "interfaces: gnc_msgs up to date"
else
  build_interfaces gnc_msgs "$top/msg"
  "$vpy" -c 'import gnc_msgs.msg' || die "gnc_msgs built but gnc_msgs.msg does not import"
  touch "$stamps/msgs"
fi

# rosbag2's player services, for clients written for `ros2 bag play`: built from the
# project's copy of the definitions unless the environment already provides the package.
if fresh rosbag2_interfaces msg/rosbag2_interfaces; then
  say "interfaces: rosbag2_interfaces up to date"
elif ! grep -qs gnc_replay "$venv/share/rosbag2_interfaces/package.xml" \
    && "$vpy" -c 'import rosbag2_interfaces.srv' 2>/dev/null; then
  say "interfaces: rosbag2_interfaces provided by the environment"
else
  build_interfaces rosbag2_interfaces "$top/msg/rosbag2_interfaces"
  touch "$stamps/rosbag2_interfaces"
fi

if fresh package pyproject.toml && "$vpy" -c 'import gnc_replay' 2>/dev/null; then
  say "package: gnc_replay up to date"
else
  say "package: installing gnc_replay (editable) ..."
  "$vpy" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e . \
    || die "installing gnc_replay failed"
  touch "$stamps/package"
fi
say "ready in $(( $(date +%s) - started )) s ($venv)"
