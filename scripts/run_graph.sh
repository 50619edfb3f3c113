#!/usr/bin/env bash
# Main job (placeholder until the graph exists): set up and report.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
echo "eyehand: environment ready; the graph is not assembled yet" >&2
exit 1
