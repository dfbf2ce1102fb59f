#!/usr/bin/env bash
# Coverage-guided fuzzing of every input surface (issue 16): the targets of fuzz/ (cargo-fuzz
# layout, its own workspace) run one after another for SECONDS each (default 30).
#
#     bash scripts/fuzz.sh [SECONDS]
#
# Installs cargo-fuzz if it is missing (`cargo install cargo-fuzz --locked`, about 1.5 min). The
# toolchain is stable: cargo fuzz passes nightly-only flags, so RUSTC_BOOTSTRAP=1 is exported
# for its builds. The targets are built without a sanitizer (the crate is safe Rust; libFuzzer's
# coverage and the panics carry the checks) and with debug assertions (overflow checks).
#
# Each target starts from its seeds, fuzz/corpus/<target>/ (committed, made by fuzz/seeds.py),
# and keeps what it finds in fuzz/work/<target>/ (not committed). Per target it prints the
# executions, the coverage (libFuzzer's final `#N ... cov: C ft: F` line) and the time; it exits
# non-zero if any target crashed (a panic is a broken contract), timed out or ran out of memory,
# with the crash's message and its input under fuzz/artifacts/<target>/. Reproduce one with
#     RUSTC_BOOTSTRAP=1 cargo fuzz run TARGET -s none -a --fuzz-dir fuzz fuzz/artifacts/TARGET/crash-...
# and minimize it with `cargo fuzz tmin` (same flags).
#
# FUZZ_TARGETS="scene urdf" restricts the run to some targets.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-30}"
targets="${FUZZ_TARGETS:-scene urdf sweep controller ecs}"
export RUSTC_BOOTSTRAP=1
flags=(-s none -a --fuzz-dir fuzz)

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz"
    started=$SECONDS
    cargo install cargo-fuzz --locked
    echo "fuzz: cargo-fuzz installed in $((SECONDS - started)) s"
fi

started=$SECONDS
cargo fuzz build "${flags[@]}"
echo "fuzz: targets built in $((SECONDS - started)) s"

mkdir -p fuzz/work
failed=()
for t in $targets; do
    mkdir -p "fuzz/work/$t" "fuzz/artifacts/$t"
    log="fuzz/work/$t.log"
    started=$SECONDS
    status=0
    cargo fuzz run "${flags[@]}" "$t" "fuzz/work/$t" "fuzz/corpus/$t" -- \
        -max_total_time="$seconds" -timeout=60 -rss_limit_mb=4096 -print_final_stats=1 >"$log" 2>&1 || status=$?
    wall=$((SECONDS - started))
    last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 || true)
    execs=$(grep -oE '^stat::number_of_executed_units: [0-9]+' "$log" | grep -oE '[0-9]+$' || true)
    cov=$(grep -oE 'cov: [0-9]+ ft: [0-9]+' <<<"$last" || true)
    echo "fuzz: $t: ${execs:-?} executions, ${cov:-no coverage line}, ${wall} s (last: ${last:-none})"
    if [ "$status" -ne 0 ]; then
        echo "fuzz: $t FAILED (exit $status); from $log:"
        { grep -A 4 'panicked at' "$log" | head -n 12; grep -E 'ERROR: libFuzzer|Test unit written|^Base64:' "$log"; } | sed 's/^/    | /'
        failed+=("$t")
    fi
done

if [ "${#failed[@]}" -ne 0 ]; then
    echo "fuzz: crashes in: ${failed[*]} (inputs in fuzz/artifacts/)"
    exit 1
fi
echo "fuzz: every target ran ${seconds} s without a crash"
