#!/usr/bin/env bash
# Builds every workspace package on its own, as `colcon build --packages-select PKG` in a fresh
# workspace where PKG's declared dependencies were built before it (a copy install, no
# symlinks, the isolated layout: colcon puts only the declared dependencies' prefixes in a
# package's build environment), then runs tests/test_package_isolation.py on that install space:
# every module of each package imports with only its declared dependencies' prefixes.
# A package.xml that misses a build or run dependency fails here.
#
#   tools/isolated_builds.sh [WORKDIR]   (default: a fresh temporary folder, removed after)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
[ -f .venv/bin/activate ] || { echo "isolated_builds: run make setup first" >&2; exit 2; }
work=${1:-$(mktemp -d /tmp/scoop-isolated.XXXXXX)}
[ $# -ge 1 ] || trap 'rm -rf "$work"' EXIT
mkdir -p "$work"
set +u
# shellcheck disable=SC1091
source tools/env.sh
set -u
# the workspace's packages, each after every one it declares (colcon build wants the test
# dependencies built too)
pkgs=$(python - "$root" <<'PY'
import pathlib, sys, xml.etree.ElementTree as ET
root = pathlib.Path(sys.argv[1])
deps = {}
for xml in sorted(root.glob("*/package.xml")):
    tree = ET.parse(xml).getroot()
    tags = ("depend", "build_depend", "buildtool_depend", "exec_depend", "build_export_depend", "test_depend")
    deps[tree.findtext("name")] = {e.text.strip() for t in tags for e in tree.iter(t) if e.text}
order = []
def visit(name):
    if name not in order:
        for d in sorted(deps[name] & deps.keys()):
            visit(d)
        order.append(name)
for name in sorted(deps):
    visit(name)
print(" ".join(order))
PY
)
n=$(echo "$pkgs" | wc -w)
i=0
start=$SECONDS
(
# the builds see the venv underlay only: nothing of this checkout's own install space
unset COLCON_PREFIX_PATH
export AMENT_PREFIX_PATH="$root/.venv" CMAKE_PREFIX_PATH="$root/.venv"
PATH=$(echo "$PATH" | tr ':' '\n' | grep -v "^$root/install" | paste -sd:)
PYTHONPATH=$(echo "${PYTHONPATH:-}" | tr ':' '\n' | grep -v "^$root/install" | paste -sd:)
export PATH PYTHONPATH
for p in $pkgs; do
  i=$((i + 1))
  t=$SECONDS
  if ! colcon --log-base "$work/log" build --build-base "$work/build" --install-base "$work/install" \
      --base-paths $(dirname "$root"/*/package.xml) --packages-select "$p" \
      --event-handlers console_cohesion- console_direct- \
      --cmake-args -DCMAKE_PROJECT_INCLUDE="$root/tools/cmake/fix_foreign_includes.cmake" -DBUILD_TESTING=OFF \
      > "$work/$p.build.log" 2>&1; then
    echo "[$i/$n] $p: colcon build --packages-select FAILED (log $work/$p.build.log)" >&2
    tail -30 "$work/$p.build.log" >&2
    exit 1
  fi
  echo "[$i/$n] $p: built alone in $((SECONDS - t)) s"
done
)
echo "all $n packages built one by one in $((SECONDS - start)) s; importing each with only its declared dependencies"
# (pytest itself runs in the checkout's environment: the test builds each package's own)
SCOOP_ISOLATION_INSTALL="$work/install" python -m pytest -q -p no:cacheprovider tests/test_package_isolation.py
