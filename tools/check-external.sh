#!/usr/bin/env bash
# Independent readers of our files: the official Python `mcap` reader and `msgpack`, in a venv
# of pinned packages, read every golden recording and a fresh `uwhunt record` file end to end,
# decode every message, validate it against the schema embedded in the file, and compare the
# per-channel counts with `uwhunt info --json`.
#
# Usage: tools/check-external.sh [UWHUNT_BINARY]
# Without an argument it builds and uses the debug binary (the profile `cargo test` already
# built, so CI compiles one profile only).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ $# -ge 1 ]; then
  bin="$1"
else
  cargo build --quiet --bin uwhunt
  bin="target/debug/uwhunt"
fi

venv=".venv-external"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tools/requirements-external.txt

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

files=()
for golden in recordings/*.mcap; do
  files+=("$golden")
done
"$bin" record --episodes 3 --set disturbance.tau_max_n=5 -o "$work/fresh.mcap" >/dev/null
files+=("$work/fresh.mcap")
"$bin" record --episodes 1 --substeps --set acoustics.mac=aloha --set scenario.max_slots=40 -o "$work/fresh-substeps.mcap" >/dev/null
files+=("$work/fresh-substeps.mcap")

for f in "${files[@]}"; do
  "$bin" info "$f" --json > "$work/info.json"
  "$venv/bin/python" tools/check_external.py "$f" "$work/info.json"
done
echo "check-external: ${#files[@]} files read independently, all consistent"
