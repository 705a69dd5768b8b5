#!/usr/bin/env bash
# Build the workspace (scripts/setup.sh) and run every package's tests with
# pytest from the workspace root (see pytest.ini). Extra arguments go to
# pytest, e.g.  bash scripts/test.sh -m "not integration" -x
# Exit code: pytest's, except that "no tests collected" (5) is a failure.
set -eo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

bash scripts/setup.sh

# shellcheck disable=SC1091
source scripts/env.sh

echo "test.sh: colcon list"
pkgs="$(.venv/bin/colcon list --base-paths src)"
echo "$pkgs"
# A package.xml that does not parse makes colcon fall back to plain Python
# silently; insist that every package is seen as ros.ament_python.
want=$(find src -mindepth 2 -maxdepth 2 -name package.xml | wc -l)
have=$(grep -c '(ros\.ament_python)$' <<<"$pkgs" || true)
if [ "$have" -ne "$want" ]; then
    echo "test.sh: ERROR: $want package.xml files under src/, but colcon sees $have ros.ament_python packages." >&2
    exit 1
fi

echo "test.sh: python -m pytest $*"
rc=0
.venv/bin/python -m pytest "$@" || rc=$?
if [ "$rc" -eq 5 ]; then
    echo "test.sh: ERROR: pytest collected no tests (exit code 5); treating it as a failure." >&2
    exit 1
fi
if [ "$rc" -ne 0 ]; then
    echo "test.sh: pytest failed with exit code $rc." >&2
fi
exit "$rc"
