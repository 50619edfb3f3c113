#!/usr/bin/env bash
# Create (or reuse) .venv at the repository root with the pinned dependencies
# and the workspace packages installed in editable mode.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
python="${PYTHON:-python3}"

if ! "$python" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' 2>/dev/null; then
  echo "eyehand: Python 3.11 or newer is needed (found: $("$python" --version 2>&1 || echo none)); set PYTHON=/path/to/python3.11" >&2
  exit 1
fi

stamp="$venv/.eyehand-installed"
want="$(cat "$0" "$root/requirements.txt" "$root/constraints.txt" "$root"/ros2_ws/src/*/setup.py | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/python" ]; then
  exit 0
fi

echo "eyehand: setting up $venv (pinned versions from requirements.txt, constraints.txt)" >&2
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
quiet() {  # run pip quietly; on failure show what it said
  if ! "$@" >"$log" 2>&1; then
    grep -v '^WARNING: Location' "$log" >&2
    echo "eyehand: setup failed: $*" >&2
    exit 1
  fi
}
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip install --quiet --disable-pip-version-check)
quiet "${pip[@]}" --upgrade 'pip>=24' 'setuptools==79.0.1' 'wheel==0.48.0'
quiet "${pip[@]}" -r "$root/requirements.txt" -c "$root/constraints.txt"
for pkg in eyehand_common eyehand_sim eyehand_foveation eyehand_grasp; do
  quiet "${pip[@]}" --no-deps --no-build-isolation -e "$root/ros2_ws/src/$pkg"
done
echo "$want" > "$stamp"
echo "eyehand: environment ready; console scripts are in $venv/bin" >&2
