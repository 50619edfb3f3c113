#!/usr/bin/env bash
# The test suite: set up .venv, make ROS 2's message parser available when
# the system can provide it, run pytest. Exits non-zero on any failure,
# including "no tests collected".
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" || exit 1

# ROS 2's own .msg parser (Debian: python3-rosidl) checks eyehand_msgs.
if ! python3 -c 'import rosidl_adapter' 2>/dev/null && ! /usr/bin/python3 -c 'import rosidl_adapter' 2>/dev/null; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "eyehand: installing Debian's python3-rosidl for the .msg parser test" >&2
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-rosidl) >/dev/null 2>&1 \
      || echo "eyehand: python3-rosidl could not be installed; the .msg parser test will say so" >&2
  fi
fi

cd "$root"
"$root/.venv/bin/python" -m pytest "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "eyehand: pytest collected no tests: failing" >&2
  exit 1
fi
exit "$rc"
