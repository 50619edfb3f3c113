#!/usr/bin/env bash
# The test suite: set up .venv (ROS 2 Jazzy from the package index, eyehand_msgs
# built with colcon), run pytest. Exits non-zero on any failure, including
# "no tests collected".
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" || exit 1

cd "$root"
"$root/.venv/bin/python" -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "eyehand: pytest collected no tests: failing" >&2
  exit 1
fi
exit "$rc"
