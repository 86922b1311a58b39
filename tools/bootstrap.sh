#!/usr/bin/env bash
# One idempotent setup for a fresh machine: Debian packages for headless MuJoCo
# rendering, the virtual environment from requirements/lock.txt, and the colcon
# workspace. Each step is skipped when its inputs are unchanged, so a second run
# takes seconds. Usage: tools/bootstrap.sh [--force]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
force=0; [ "${1:-}" = "--force" ] && force=1
say() { printf '[bootstrap] %s\n' "$*"; }
# One bootstrap at a time in this checkout (parallel colcon builds would corrupt build/).
exec 9>"$root/.bootstrap.lock"
flock 9

# 1. Debian packages (EGL/OSMesa for offscreen MuJoCo rendering).
debs=(libegl1 libgl1-mesa-dri libegl-mesa0 libosmesa6 libglfw3)
missing=()
for d in "${debs[@]}"; do dpkg -s "$d" >/dev/null 2>&1 || missing+=("$d"); done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# 2. Virtual environment from the lock file.
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null || py=python3
if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $($py --version)"
  "$py" -m venv .venv
fi
lock_hash=$(sha256sum requirements/lock.txt | cut -d' ' -f1)
if [ $force = 1 ] || [ "$(cat .venv/.lock-stamp 2>/dev/null)" != "$lock_hash" ]; then
  say "installing requirements/lock.txt"
  # pip warns about every configured local index folder that lacks a package: drop that noise.
  quiet() { "$@" 2>&1 | { grep -v "is ignored: it is neither a file nor a directory" || true; }; }
  quiet .venv/bin/python -m pip install -q --upgrade "pip<26"
  quiet .venv/bin/python -m pip install -q -r requirements/lock.txt
  echo "$lock_hash" > .venv/.lock-stamp
fi
# The venv is the ROS underlay: colcon chains it through local_setup.*.
for sh in sh bash; do
  cat > ".venv/local_setup.$sh" <<SETUP
export AMENT_PREFIX_PATH="$root/.venv\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$root/.venv\${CMAKE_PREFIX_PATH:+:\$CMAKE_PREFIX_PATH}"
SETUP
done

# 3. colcon workspace (symlink install: Python edits need no rebuild).
pkgs=(tf2_msgs controller_manager_msgs scoop_msgs scoop_description scoop_node scoop_perception scoop_model scoop_planner scoop_arm_driver scoop_sim scoop_bringup scoop_experiments)
build_hash=$( {
  echo "$lock_hash"
  for p in "${pkgs[@]}"; do
    find "$p" -maxdepth 2 \( -name package.xml -o -name setup.py -o -name setup.cfg -o -name CMakeLists.txt \
      -o -path "*/msg/*" -o -path "*/srv/*" -o -path "*/action/*" -o -path "*/config/*" -o -path "*/launch/*" \
      -o -path "*/resource/*" \) -type f -print0 | sort -z | xargs -0 sha256sum
  done
  sha256sum tools/cmake/fix_foreign_includes.cmake
} | sha256sum | cut -d' ' -f1)
if [ $force = 1 ] || [ ! -f install/setup.bash ] || [ "$(cat .bootstrap-stamp 2>/dev/null)" != "$build_hash" ]; then
  say "building the workspace with colcon"
  set +u
  # shellcheck disable=SC1091
  source tools/env.sh
  set -u
  # A file moved or deleted in the source leaves a dangling link in a symlink-install build
  # folder, on which colcon's copy step fails: drop those first.
  [ -d build ] && find build -xtype l -delete
  # Console scripts are regenerated from each setup.py: drop the old ones, so a script that
  # moved to another package does not linger on PATH.
  for p in "${pkgs[@]}"; do rm -rf "install/$p/lib/$p"; done
  colcon --log-base log build --symlink-install --base-paths "${pkgs[@]}" \
    --event-handlers console_cohesion- summary+ \
    --cmake-args -DCMAKE_PROJECT_INCLUDE="$root/tools/cmake/fix_foreign_includes.cmake" -DBUILD_TESTING=OFF
  echo "$build_hash" > .bootstrap-stamp
fi
say "ready: source tools/env.sh"
