#!/bin/sh
# Our arm bundle against Pinocchio's, in one sitting: ROUNDS (default 3) alternations of
# `cargo bench --bench model -- "arm bundle"` and the Pinocchio bundle (both variants), then
# the median of each side's per-round figures. Ours is criterion's point estimate of the
# mean; Pinocchio's is the median over 200 batches of the mean per call.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
cd "$here/../.."
rounds=${ROUNDS:-3}
log=${TMPDIR:-/tmp}/moca-compare.$$
: > "$log"
i=0
while [ "$i" -lt "$rounds" ]; do
  i=$((i + 1))
  cargo bench --quiet --bench model -- "arm bundle" 2>/dev/null | sed -n 's/.*time: *\[[^ ]* [^ ]* \([0-9.]*\) \([^ ]*\) .*/ours \1 \2/p' >> "$log"
  "$here/run.sh" 2>/dev/null | grep '"pinocchio arm bundle' | sed 's/.*"median_ns":\([0-9.]*\).*/pinocchio \1 ns/' >> "$log"
done
python3 - "$log" <<'PY'
import statistics, sys
ours, pin = [], []
for line in open(sys.argv[1]):
    who, value, unit = line.split()
    ns = float(value) * (1000.0 if unit in ("µs", "us") else 1.0)
    (ours if who == "ours" else pin).append(ns)
# Pinocchio's figure per round: the faster of its variants and ways.
per_round = [min(pin[k:k + 4]) for k in range(0, len(pin), 4)]
o, p = statistics.median(ours), statistics.median(per_round)
print(f"ours (moca-model arm bundle):      {', '.join(f'{x:.0f}' for x in ours)} ns -> median {o:.0f} ns")
print(f"pinocchio (best way and variant):  {', '.join(f'{x:.0f}' for x in per_round)} ns -> median {p:.0f} ns")
print(f"ratio ours / pinocchio: {o / p:.2f}")
PY
rm -f "$log"
