#!/usr/bin/env bash
# Tables I and II (tools/tables_at_commit.py: seeded synthetic databases, the four methods) by
# the code of COMMIT, checked out into a temporary git worktree; the venv and this checkout's
# install space serve the rest (scoop_description's config files).
#   tools/tables_at_commit.sh 6e470cb    # before the one-way layers (issue 13)
#   tools/tables_at_commit.sh eed1304    # after the last issue-13 refactor
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
[ $# -eq 1 ] || { echo "usage: tools/tables_at_commit.sh COMMIT" >&2; exit 2; }
tree=$(mktemp -d /tmp/scoop-tables.XXXXXX)
trap 'git -C "$root" worktree remove --force "$tree" >/dev/null 2>&1 || rm -rf "$tree"' EXIT
git -C "$root" worktree add -q --detach "$tree" "$1"
set +u
# shellcheck disable=SC1091
source "$root/tools/env.sh"
set -u
src="$tree/scoop_model:$tree/scoop_perception:$tree/scoop_description:$tree/scoop_node"
PYTHONPATH="$src:${PYTHONPATH:-}" python "$root/tools/tables_at_commit.py"
