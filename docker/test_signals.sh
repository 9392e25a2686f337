#!/usr/bin/env bash
# Host-side check that killing docker/run (SIGTERM, or SIGINT as Ctrl-C sends) stops the command
# running in the container within 20 s.  Run by .ci/run when docker/run uses a container.
set -uo pipefail
cd "$(dirname "$0")/.."
fail=0
for sig in TERM INT; do
  marker="fenics_hom_signal_probe_${sig}_$$"
  log=$(mktemp)
  docker/run python3 -c "import sys, time; print('up', flush=True); time.sleep(300)" "$marker" \
    >"$log" 2>&1 &
  pid=$!
  for _ in $(seq 120); do grep -q up "$log" && break; sleep 0.5; done
  if ! grep -q up "$log"; then echo "signals: the command did not start"; cat "$log"; exit 1; fi
  kill -s "$sig" "$pid"
  gone=0
  for _ in $(seq 40); do
    if ! pgrep -f "$marker" >/dev/null; then gone=1; break; fi
    sleep 0.5
  done
  wait "$pid" 2>/dev/null
  if [ "$gone" = 1 ]; then
    echo "signals: SIG$sig to docker/run stopped the container's command"
  else
    echo "signals: SIG$sig to docker/run left the command running"; fail=1
    pkill -f "$marker"
  fi
  rm -f "$log"
done
exit $fail
