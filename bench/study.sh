#!/usr/bin/env bash
# Analysis throughput of a study: a 16-participant x 4-trial compliance study
# (tasks t1, t2, each with both visualisations) is run on the real
# compliance-sim rig with simulated participants and the simulator unpaced
# (hhr-sim --speed 0, via `hhr study sim --speed 0`): real logs in the real
# format. Then `hhr study report` reads all 64 logs and writes the HTML
# report with its plots; analysis_s is the median wall time of 3 reports.
# Target: analysis_s < 60 on this machine.
set -euo pipefail
cd "$(dirname "$0")/.."
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
export HHR_STUDY_ROOT="$work/studies"
# a private port: other rigs on this machine must not reach this bus
export LCM_DEFAULT_URL="udpm://239.255.76.67:$((21000 + $$ % 3000))?ttl=0&recv_buf_size=4194304"
P=16
t0=$EPOCHREALTIME
hhr study sim compliance --participants $P --tasks t1,t2 --speed 0 --no-report > "$work/sim.log" 2>&1 || {
  tail -20 "$work/sim.log" >&2; exit 1; }
t1=$EPOCHREALTIME
times=()
for i in 1 2 3; do
  s=$EPOCHREALTIME
  hhr study report compliance --participants $P --tasks t1,t2 --no-progress --out "$work/report" > /dev/null
  e=$EPOCHREALTIME
  times+=("$s:$e")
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
