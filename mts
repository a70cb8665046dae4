#!/usr/bin/env bash
# mts: the project's one entry point.
#
# First use sets everything up, idempotently: a .venv with the pinned dependencies
# (requirements.lock), the fix for the ROS wheels' hard-coded CMake paths, and a colcon
# build of the workspace. Then it runs a verb: `./mts demo`, `./mts test`, `./mts --help`.
# Each step is skipped when its inputs have not changed since it last succeeded.
set -euo pipefail

WS="$(cd "$(dirname "$(readlink -f "${BASH_SOURCE[0]}")")" && pwd)"
VENV="$WS/.venv"
PY="${MTS_PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3.12 python3.13 python3.10 python3; do
    if command -v "$cand" >/dev/null 2>&1; then PY="$cand"; break; fi
  done
fi

say() { printf '[mts setup] %s\n' "$*" >&2; }

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }

setup_venv() {
  local want have
  want="$(hash_of "$WS/requirements.lock")"
  have="$(cat "$VENV/.mts-requirements" 2>/dev/null || true)"
  if [ "$want" = "$have" ] && [ -x "$VENV/bin/python" ]; then return 0; fi
  say "creating $VENV with $PY and the pinned dependencies (about a minute)"
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r "$WS/requirements.lock" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
  echo "$want" > "$VENV/.mts-requirements"
  rm -f "$VENV/.mts-cmake-fixed"
}

fix_cmake_paths() {
  # The wheels' CMake export files name the wheel build machine's Python include and numpy
  # include directories; point them at this interpreter's (ENVIRONMENT.md).
  [ -f "$VENV/.mts-cmake-fixed" ] && return 0
  say "rewriting the wheels' hard-coded CMake include paths"
  "$VENV/bin/python" - "$VENV" <<'PYEOF'
import glob, sys, sysconfig
import numpy
venv = sys.argv[1]
inc = sysconfig.get_paths()["include"]
np_inc = numpy.get_include()
old_np = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
old_inc = "/opt/python/cp311-cp311/include/python3.11"
n = 0
for path in glob.glob(f"{venv}/share/*/cmake/*.cmake"):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    new = text.replace(old_np, np_inc).replace(old_inc, inc)
    if new != text:
        with open(path, "w", encoding="utf-8") as f:
            f.write(new)
        n += 1
print(f"[mts setup] fixed {n} CMake files", file=sys.stderr)
PYEOF
  touch "$VENV/.mts-cmake-fixed"
}

build_inputs_hash() {
  # What a rebuild depends on: the interface definitions, the package manifests and the set
  # of installed data files. Python sources are symlinked (--symlink-install) and need none.
  (
    cd "$WS"
    find mts_interfaces vendor mts_bringup/config mts_bringup/launch src/*/resource mts_bringup/resource src/*/*/data \
      -type f ! -name '*.pyc' | sort
    cat mts_interfaces/CMakeLists.txt mts_interfaces/msg/* mts_interfaces/srv/* vendor/*/CMakeLists.txt vendor/*/msg/* \
      */package.xml src/*/package.xml */setup.py src/*/setup.py */setup.cfg src/*/setup.cfg \
      colcon.meta
  ) | sha256sum | cut -d' ' -f1
}

colcon_build() {
  local want have
  want="$(build_inputs_hash)"
  have="$(cat "$WS/install/.mts-build" 2>/dev/null || true)"
  if [ "$want" = "$have" ] && [ -d "$WS/install/mts_interfaces" ]; then return 0; fi
  say "colcon build (interfaces and packages)"
  (
    cd "$WS"
    export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
    export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
    # interface packages the venv lacks (no wheel): vendor/README.md
    # the Python packages' build trees hold symlinks to their data files: one that moved or was
    # removed leaves a dangling link that fails the copy; they rebuild in seconds
    rm -rf build/mts_core build/mts_nodes build/mts_bringup
    local vendored=()
    for pkg in vendor/*/; do
      pkg="${pkg%/}"
      env -u PYTHONPATH "$VENV/bin/python" -c "import ${pkg#vendor/}" 2>/dev/null || vendored+=("$pkg")
    done
    "$VENV/bin/colcon" --log-base "$WS/log" build --symlink-install \
      --base-paths mts_interfaces src mts_bringup ${vendored[@]+"${vendored[@]}"} \
      --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
      --event-handlers console_cohesion- summary+ status- 2>&1 \
      | grep -v "local_setup" | grep -v "^$" >&2
  ) || { say "colcon build failed: see $WS/log/latest_build"; exit 1; }
  echo "$want" > "$WS/install/.mts-build"
}

install_console_script() {
  # `mts` inside the venv: the same command line, with the workspace environment.
  local target="$VENV/bin/mts"
  if [ -f "$target" ] && grep -q "$WS/mts" "$target" 2>/dev/null; then return 0; fi
  printf '#!/usr/bin/env bash\nexec "%s" "$@"\n' "$WS/mts" > "$target"
  chmod +x "$target"
}

workspace_env() {
  export VIRTUAL_ENV="$VENV"
  export PATH="$VENV/bin:$PATH"
  export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export COLCON_TRACE="${COLCON_TRACE:-}"
  set +u
  # shellcheck disable=SC1091
  source "$WS/install/setup.bash"
  set -u
  export MTS_WORKSPACE="$WS"
  export PYTHONUNBUFFERED=1
}

if [ -z "$PY" ]; then echo "mts: no python3 found on PATH" >&2; exit 1; fi
# One set-up at a time: parallel calls wait here instead of building over each other.
exec 9>"$WS/.mts-setup.lock"
flock 9
setup_venv
fix_cmake_paths
colcon_build
install_console_script
flock -u 9
exec 9>&-
workspace_env
# the core loop's compiled modules (mts_core.compiled): built in the background when there is
# none for this source; until then the same source runs interpreted
"$VENV/bin/python" -m mts_core.compiled start >/dev/null 2>&1 || true
exec "$VENV/bin/python" -m mts_bringup.cli "$@"
