#!/usr/bin/env bash
# Build the ackermann_msgs interface package in ros/ackermann_msgs with the rosidl generator
# wheels (ros/requirements-build.txt) and install it into the prefix of the active Python
# environment, where the ROS wheels live: its Python package lands in site-packages and its
# libraries in <prefix>/lib, which the wheels' loader already puts on the library path.
#
#   . venv/bin/activate && pip install -r ros/requirements-build.txt && bash ros/build_msgs.sh
#
# Fails with one line on stderr (and a non-zero status) when something is missing.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
python=${PYTHON:-python}
fail() { echo "build_msgs: $*" >&2; exit 1; }

prefix=$("$python" -c 'import sys; print(sys.prefix)') || fail "no Python at '$python'"
[ -f "$prefix/share/rosidl_default_generators/cmake/rosidl_default_generatorsConfig.cmake" ] \
    || fail "the rosidl generator wheels are not installed in $prefix (pip install -r ros/requirements-build.txt)"
[ -f "$prefix/share/std_msgs/package.xml" ] || fail "std_msgs is not installed in $prefix (pip install ros-std-msgs)"
command -v cmake >/dev/null || fail "cmake not found (pip install cmake)"
command -v "${CC:-cc}" >/dev/null || fail "no C compiler (${CC:-cc})"

# The wheels' CMake targets name the include directories of the machine they were built on
# (/opt/python/cpXY-cpXY/include/pythonX.Y and numpy's headers under that prefix). Point the
# missing ones at this Python's and numpy's headers.
py_include=$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
np_include=$("$python" -c 'import numpy; print(numpy.get_include())') || fail "numpy is not installed in $prefix"
grep -rhoE '/opt/python/[^;" )]*/include(/python[0-9.]+)?' "$prefix/share" 2>/dev/null | sort -u | while read -r path; do
    [ -e "$path" ] && continue
    case "$path" in
        */numpy/_core/include|*/numpy/core/include) target=$np_include ;;
        */include/python*) target=$py_include ;;
        *) continue ;;
    esac
    mkdir -p "$(dirname "$path")" 2>/dev/null && ln -s "$target" "$path" 2>/dev/null \
        || fail "cannot create $path -> $target (the wheels' CMake files need it; run as a user who can write it)"
done

build=$(mktemp -d "${TMPDIR:-/tmp}/ackermann_msgs_build.XXXXXX")
trap 'rm -rf "$build"' EXIT
export AMENT_PREFIX_PATH="$prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$prefix${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
cmake -S "$here/ackermann_msgs" -B "$build" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
    -DCMAKE_INSTALL_PREFIX="$prefix" -DPython3_EXECUTABLE="$(command -v "$python")" >"$build.log" 2>&1 \
    || { tail -20 "$build.log" >&2; fail "configuring ackermann_msgs failed (log above)"; }
cmake --build "$build" -j "${JOBS:-2}" >>"$build.log" 2>&1 \
    || { tail -20 "$build.log" >&2; fail "building ackermann_msgs failed (log above)"; }
cmake --install "$build" >>"$build.log" 2>&1 || { tail -20 "$build.log" >&2; fail "installing ackermann_msgs failed"; }
rm -f "$build.log"
"$python" -c 'from ackermann_msgs.msg import AckermannDriveStamped; AckermannDriveStamped()' \
    || fail "ackermann_msgs was installed into $prefix but does not import"
echo "build_msgs: ackermann_msgs installed into $prefix"
