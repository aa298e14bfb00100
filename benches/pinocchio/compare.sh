#!/bin/sh
# Our model bundles against Pinocchio's, in one sitting: ROUNDS (default 3) alternations of
# `cargo bench --bench model -- bundle` (the arm's 7-DoF bundle and the whole body's 10-DoF
# one) and the Pinocchio bundles (both variants), then the median of each side's per-round
# figures, per bundle. Ours is criterion's point estimate of the mean; Pinocchio's is the
# median over 200 batches of the mean per call, the faster of its variants and ways.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
cd "$here/../.."
rounds=${ROUNDS:-3}
log=${TMPDIR:-/tmp}/moca-compare.$$
: > "$log"
i=0
while [ "$i" -lt "$rounds" ]; do
  i=$((i + 1))
  echo "# round $i" >> "$log"
  cargo bench --quiet --bench model -- bundle 2>/dev/null >> "$log"
  "$here/run.sh" 2>/dev/null | grep '"pinocchio .* bundle' >> "$log"
done
python3 - "$log" <<'PY'
import json, re, statistics, sys
ours = {"arm": [], "whole-body": []}
pin = {"arm": [], "whole-body": []}
name, round_pin = None, None
units = {"ns": 1.0, "µs": 1e3, "us": 1e3, "ms": 1e6}
for line in open(sys.argv[1]):
    if line.startswith("# round"):
        if round_pin:
            for k, v in round_pin.items():
                if v:
                    pin[k].append(min(v))
        round_pin = {"arm": [], "whole-body": []}
        continue
    if line.startswith("{"):
        j = json.loads(line)
        kind = "whole-body" if j["bench"].startswith("pinocchio whole-body") else "arm"
        round_pin[kind].append(j["median_ns"])
        continue
    m = re.match(r"^(arm|whole-body) bundle", line)
    if m:
        name = m.group(1)
    t = re.search(r"time:\s*\[\S+ \S+ ([0-9.]+) (\S+)", line)
    if t and name:
        ours[name].append(float(t.group(1)) * units[t.group(2)])
        name = None
if round_pin:
    for k, v in round_pin.items():
        if v:
            pin[k].append(min(v))
for kind in ("arm", "whole-body"):
    o, p = statistics.median(ours[kind]), statistics.median(pin[kind])
    print(f"{kind} bundle, ours:      {', '.join(f'{x:.0f}' for x in ours[kind])} ns -> median {o:.0f} ns")
    print(f"{kind} bundle, pinocchio: {', '.join(f'{x:.0f}' for x in pin[kind])} ns -> median {p:.0f} ns")
    print(f"{kind} bundle, ratio ours / pinocchio: {o / p:.2f}")
PY
rm -f "$log"
