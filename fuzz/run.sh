#!/usr/bin/env bash
# The coverage-guided campaign: every target of fuzz/ (one per reader of moca::readers) run for
# RUNS inputs (default 10^6) from its corpus, JOBS targets at a time (default 2), each one's
# libFuzzer summary in fuzz/logs/<target>.log; then each corpus minimised (cargo fuzz cmin)
# and packed again into fuzz/corpus.tar.gz, the committed corpora (unpacked into fuzz/corpus/
# when that is missing). A crash leaves its input in fuzz/artifacts/<target>/ and fails the
# run. Needs `cargo install cargo-fuzz`; stable rustc takes cargo fuzz's -Z flags with
# RUSTC_BOOTSTRAP=1.
set -euo pipefail
cd "$(dirname "$0")"
RUNS=${RUNS:-1000000}
JOBS=${JOBS:-2}
export RUSTC_BOOTSTRAP=1
[ -d corpus ] || tar xzf corpus.tar.gz
targets=$(cargo fuzz list --fuzz-dir .)
cargo fuzz build --fuzz-dir . -O
mkdir -p logs
for t in $targets; do mkdir -p "corpus/$t"; done
echo "$targets" | xargs -P "$JOBS" -I{} sh -c \
    'cargo fuzz run --fuzz-dir . -O {} corpus/{} -- -runs='"$RUNS"' -print_final_stats=1 > logs/{}.log 2>&1 \
     && echo "{}: $(grep -o "Done [0-9]* runs in [0-9]* second(s)" logs/{}.log)" \
     || { echo "{}: FAILED, see fuzz/logs/{}.log"; exit 255; }'
for t in $targets; do
    cargo fuzz cmin --fuzz-dir . -O "$t" "corpus/$t" > "logs/cmin_$t.log" 2>&1
done
tar czf corpus.tar.gz corpus
