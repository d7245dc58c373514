#!/usr/bin/env bash
# Photographs an .rrd file in the Rerun web viewer 0.36.3, as a user sees it.
#
# Usage: tools/screenshot-rrd.sh FILE.rrd OUT.png [WAIT_SECONDS] [TIME]
#
# TIME puts the time cursor at a chosen time of the blueprint's timeline (a run's: `slot`, so
# `60` is slot 60 of the run; a training recording's: `episode`), typed into the time panel's
# time box (uwhunt's blueprints open paused) before the photograph.
#
# Serves FILE.rrd with `rerun --bind 127.0.0.1 --serve-web` (the pinned rerun-sdk's CLI), opens
# the viewer in Debian's headless chromium (WebGL on SwiftShader: `&renderer=webgl`) driven by
# Python playwright (no browser download: it uses /usr/bin/chromium), lets it load, and saves a
# screenshot. Installs chromium (apt) and playwright (pip) when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
rrd="$(realpath "$1")"
out="$2"
wait_s="${3:-20}"
at_time="${4:-}"

venv=".venv-external"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tools/requirements-external.txt playwright==1.66.0
if [ ! -x /usr/bin/chromium ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium
fi

web_port=19090
grpc_port=19876
# In its own process group, so the viewer server (a child of the pip entry point) is stopped
# with it.
RERUN_ANALYTICS=0 setsid "$venv/bin/rerun" --bind 127.0.0.1 --serve-web --web-viewer-port "$web_port" --port "$grpc_port" "$rrd" >/tmp/uwhunt-rerun-serve.log 2>&1 &
server=$!
trap 'kill -- -$server 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do
  if (echo > /dev/tcp/127.0.0.1/$web_port) 2>/dev/null; then break; fi
  sleep 0.2
done
url="http://127.0.0.1:${web_port}/?url=rerun%2Bhttp://127.0.0.1:${grpc_port}/proxy&renderer=webgl"
"$venv/bin/python" tools/screenshot_rrd.py "$url" "$out" "$wait_s" ${at_time:+"$at_time"}
echo "wrote $out"
