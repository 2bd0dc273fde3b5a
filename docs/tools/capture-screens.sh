#!/usr/bin/env bash
# Regenerates the text captures of docs/capture-screens.md: a whole emulated session of
# `canter capture` under tmux (100 x 32), with a nudged point, a re-base with a bad touch, a
# kill -9 and a resume, a skipped marker and the end. Prints the captures, one per heading.
#   bash docs/tools/capture-screens.sh [path/to/canter]  > /tmp/screens.txt
set -euo pipefail
bin=${1:-target/release/canter}
bin=$(realpath "$bin")
root=$(cd "$(dirname "$0")/../.." && pwd)
dir=$(mktemp -d)
trap 'tmux -L canter-screens kill-server 2>/dev/null || true; rm -rf "$dir"' EXIT
s="$dir/s"
start() {
  tmux -L canter-screens new-session -d -x 100 -y 32 -c "$dir" \
    "exec $bin capture --session $s $1 --canonical $root/canonical/horse.glb"
}
screen() { tmux -L canter-screens capture-pane -p; }
wait_for() {
  for _ in $(seq 1 400); do
    if screen | grep -qF -- "$1"; then return 0; fi
    sleep 0.05
  done
  echo "never saw: $1" >&2; screen >&2; exit 1
}
count() { grep -c "\"event\":\"$1\"" "$s/journal.jsonl" 2>/dev/null || true; }
key() { tmux -L canter-screens send-keys "$@"; }
# Press Enter until the journal holds $2 entries of kind $1.
press_until() {
  local kind=$1 want=$2 tries=0
  while [ "$(count "$kind")" -lt "$want" ]; do
    key Enter
    for _ in $(seq 1 60); do
      [ "$(count "$kind")" -ge "$want" ] && break
      sleep 0.05
    done
    tries=$((tries + 1))
    [ $tries -lt 20 ] || { echo "no $kind $want" >&2; screen >&2; exit 1; }
  done
}
show() { echo "=== $1"; screen; }

start --emulate
wait_for tip
show "first"
for n in $(seq 1 29); do press_until capture "$n"; done
for _ in $(seq 1 8); do key X; done
sleep 0.3
press_until capture 30
wait_for "CHECK"
show "check"
sleep 6
show "report"
key '?'
wait_for "Help: keys"
show "help"
key Escape
# The operator looks, and retakes it.
key BSpace
wait_for "retake t18"
press_until capture 31
for n in $(seq 32 51); do press_until capture "$n"; done
sleep 0.3
show "right side"
key l
wait_for RE-BASING
press_until rebase_point 1
key Y
sleep 0.3
press_until rebase_point 2
press_until rebase_point 3
wait_for "FIT POOR"
show "re-base warning"
press_until rebase_point 4
wait_for "l to accept, or touch more"
key l
wait_for "re-based"
for n in $(seq 52 56); do press_until capture "$n"; done
kill -9 "$(tmux -L canter-screens list-panes -F '#{pane_pid}')"
tmux -L canter-screens kill-server 2>/dev/null || true
while tmux -L canter-screens has-session 2>/dev/null; do sleep 0.1; done
sleep 0.5
start ""
wait_for RESUMED
wait_for tip
show "resumed"
key Enter
wait_for "BASE MOVED"
show "base moved"
key B
sleep 0.3
key Enter
wait_for confirmed
show "confirmed"
key s
sleep 0.2
while ! screen | grep -qF "DONE:"; do press_until capture $(($(count capture) + 1)); done
wait_for "outputs written"
show "end"
