#!/usr/bin/env bash
# Runs every fuzz target of fuzz/ for SECONDS each (default 600), two at a time, and prints each
# target's executions and coverage. Needs cargo-fuzz (`cargo install cargo-fuzz`); on the stable
# toolchain RUSTC_BOOTSTRAP=1 stands in for nightly. Seed corpora come from the project's own
# files (assets/, profiles/, the demo model's shards and run configurations, the reference
# fixtures' .npy and .pt files, the presets' configurations in fuzz/seeds/); crashes land in
# fuzz/artifacts/TARGET/.
#
#   scripts/fuzz.sh [SECONDS] [TARGET ...]
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
seconds=${1:-600}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(bvh wav profile_toml safetensors http_head npy pytorch_zip burn_pytorch run_config)
export RUSTC_BOOTSTRAP=1
unset CARGO_TARGET_DIR

seed() {
  local t=$1 dir=corpus/$1
  mkdir -p "$dir"
  case $t in
    bvh) cp ../assets/examples/*.bvh "$dir"/ ;;
    wav) cp ../assets/speech/*.wav "$dir"/ ;;
    profile_toml) cp ../profiles/*.toml ../assets/profiles/*.toml "$dir"/ ;;
    safetensors) find ../models -name '*.safetensors' -size -2M -exec cp {} "$dir"/ \; ;;
    npy) find ../crates -name '*.npy' -size -1024k -exec cp {} "$dir"/ \; ;;
    pytorch_zip | burn_pytorch) find ../crates -name '*.pt' -size -2M | head -20 | while read -r f; do cp "$f" "$dir/$(echo "$f" | tr / _)"; done ;;
    run_config)
      cp seeds/run_config/* "$dir"/
      for f in ../models/demo/*/config.toml ../models/demo/*/*/config.toml ../crates/ug-models/tests/golden/wavlm/*config.json; do
        cp "$f" "$dir/$(echo "$f" | tr / _)"
      done ;;
    http_head)
      printf 'GET /api/info HTTP/1.1\r\nHost: x\r\n\r\n' > "$dir/get"
      printf 'POST /api/generate?style=Happy&steps=10 HTTP/1.1\r\nContent-Length: 4\r\n\r\nRIFF' > "$dir/post"
      printf 'GET /api/live HTTP/1.1\r\nUpgrade: websocket\r\nSec-WebSocket-Key: dGhlIHNhbXBsZQ==\r\n\r\n' > "$dir/live" ;;
  esac
}

for t in "${targets[@]}"; do cargo fuzz build -O "$t"; done
for t in "${targets[@]}"; do seed "$t"; done
run() {
  local t=$1
  cargo fuzz run -O "$t" "corpus/$t" -- -max_total_time="$seconds" -print_final_stats=1 -rss_limit_mb=4096 \
    > "logs/$t.log" 2>&1 || echo "$t: FAILED (see fuzz/logs/$t.log and fuzz/artifacts/$t/)"
}
mkdir -p logs
i=0
for t in "${targets[@]}"; do
  run "$t" &
  i=$((i + 1))
  if [ $((i % 2)) -eq 0 ]; then wait; fi
done
wait
for t in "${targets[@]}"; do
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "logs/$t.log" | grep -o '[0-9]*$' || echo '?')
  cov=$(grep -o 'cov: [0-9]*' "logs/$t.log" | tail -1 || echo 'cov: ?')
  crashes=$(ls "artifacts/$t" 2>/dev/null | wc -l)
  echo "$t: $execs executions, $cov, $crashes crash files"
done
