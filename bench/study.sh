#!/usr/bin/env bash
# Analysis throughput of a study: a 16-participant x 4-trial compliance study
# (tasks t1, t2, each with both visualisations) is run on the real
# compliance-sim rig with simulated participants and the simulator unpaced
# (hhr-sim --speed 0, via `hhr study sim --speed 0`): real logs in the real
# format. Then `hhr study report` reads all 64 logs and writes the HTML
# report with its plots; analysis_s is the median wall time of 3 reports.
# Target: analysis_s < 60 on this machine. QUICK=1: 4 participants (16 logs).
# The study run prints its own estimate and the time left after each trial (passed
# through to stderr); the report phase's estimate follows from the logs it reads.
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export HHR_STUDY_ROOT="$work/studies"
# a private port: other rigs on this machine must not reach this bus
export LCM_DEFAULT_URL="udpm://239.255.76.67:$((21000 + $$ % 3000))?ttl=0&recv_buf_size=4194304"
P=16
quick=(--quick "make bench-study QUICK=1")
if [ "${QUICK:-0}" != 0 ]; then P=4; quick=(); fi
t0=$EPOCHREALTIME
# the study's own lines (its estimate, the time left) to stderr, everything to sim.log
set +e
hhr study sim compliance --participants $P --tasks t1,t2 --speed 0 --no-report 2>&1 \
  | tee "$work/sim.log" | grep --line-buffered '^study [a-z-]*:' >&2
rc=${PIPESTATUS[0]}
set -e
if [ "$rc" != 0 ]; then tail -20 "$work/sim.log" >&2; exit 1; fi
t1=$EPOCHREALTIME
# the report reads every log: REPORT_CPU_S per trial log (8.7 s for 64 logs on a quiet machine)
read -r slow why < <(python -c 'from hhr.benchtime import cpu_slowdown; print(*cpu_slowdown())')
per=$(python -c "print(0.14 * 4 * $P * $slow)")
python -m hhr.benchtime start "$work/plan.json" study-report \
  "3 reports of $((P * 4)) logs, ~0.14 s of CPU per log, $why" "${quick[@]}" r1=$per r2=$per r3=$per
times=()
for i in 1 2 3; do
  s=$EPOCHREALTIME
  hhr study report compliance --participants $P --tasks t1,t2 --no-progress --out "$work/report" > /dev/null
  e=$EPOCHREALTIME
  times+=("$s:$e")
  python -m hhr.benchtime done "$work/plan.json"
done
python3 - "$work/report/data.json" "$t0:$t1" "${times[@]}" <<'PY'
import json, statistics, sys
data = json.load(open(sys.argv[1]))
span = lambda x: float(x.split(":")[1]) - float(x.split(":")[0])
gen = span(sys.argv[2])
ts = [span(x) for x in sys.argv[3:]]
print(json.dumps({"bench": "study", "participants": len({r["participant"] for r in data["trials"]}),
                  "trials": len(data["trials"]), "analysis_s": round(statistics.median(ts), 2),
                  "analysis_s_runs": [round(t, 2) for t in ts], "not_analysed": len(data["problems"]),
                  "logs": "hhr-sim --speed 0 on procman/compliance-sim.procman",
                  "generate_s": round(gen, 1), "target_s": 60}))
PY
