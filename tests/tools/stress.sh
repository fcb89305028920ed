#!/usr/bin/env bash
# `make test-stress`: the whole `make test` RUNS times in a row while a CPU hog keeps every
# core busy, then one line per run and a closing "N passed, N failed" (runs, not tests).
#
# usage: stress.sh OUTDIR RUNS TARGET [MAKE ARGS...]
#   OUTDIR gets run-N.log (each run's output) and result.json (what `make bench` reports);
#   TARGET is what each run makes (test; test-py with PYTEST_ARGS=... for a subset).
# The hog: stress-ng --cpu N (sys-deps installs it), else N Python busy loops; either is
# started here and stopped (by its pid) when the script ends, however it ends.
set -u
out=$1 runs=$2 target=$3
shift 3
mkdir -p "$out"
cores=$(nproc)
hogs=()
stop_hogs() {
  local pid
  for pid in "${hogs[@]}"; do kill "$pid" 2>/dev/null; done
  for pid in "${hogs[@]}"; do wait "$pid" 2>/dev/null; done
  hogs=()
}
run_pid=""
trap stop_hogs EXIT
# a signal ends the run under way too (make runs in the background so `wait` returns at once)
trap '[ -n "$run_pid" ] && kill "$run_pid" 2>/dev/null; exit 130' INT TERM
if command -v stress-ng >/dev/null; then
  hog="stress-ng --cpu $cores"
  stress-ng --cpu "$cores" --quiet >/dev/null 2>&1 &
  hogs+=($!)
else
  hog="$cores Python busy loops"
  for _ in $(seq "$cores"); do
    "${SYSPY:-python3}" -c 'while True: pass' &
    hogs+=($!)
  done
fi
echo "test-stress: $runs x make $target $* with $hog running"
results=() failed=0
for i in $(seq "$runs"); do
  t0=$(date +%s)
  make --no-print-directory "$target" "$@" >"$out/run-$i.log" 2>&1 &
  run_pid=$!
  wait "$run_pid"
  rc=$?
  run_pid=""
  secs=$(($(date +%s) - t0))
  summary=$(grep -E '[0-9]+ (passed|failed)' "$out/run-$i.log" | tail -1)
  if [ "$rc" = 0 ]; then word=passed; else word=FAILED; failed=$((failed + 1)); fi
  echo "run $i: $word in ${secs} s (${summary:-no summary}; log $out/run-$i.log)"
  results+=("{\"run\": $i, \"rc\": $rc, \"seconds\": $secs}")
done
stop_hogs
args="$*"
cat >"$out/result.json" <<JSON
{"finished": "$(date -u +%Y-%m-%dT%H:%M:%SZ)", "target": "$target", "args": "${args//\"/\\\"}",
 "hog": "$hog", "runs": $runs, "failed": $failed, "results": [$(IFS=,; echo "${results[*]}")]}
JSON
echo "test-stress: $((runs - failed)) passed, $failed failed (runs of make $target under $hog)"
[ "$failed" = 0 ]
