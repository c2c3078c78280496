#!/usr/bin/env bash
# Trains the embedded demo model set and installs it under models/demo/:
#   synth (zeggs + trinity, espeak-ng speech) → prepare → train retarget (tiny preset)
#   → encode → train diffusion (small preset) → copy the inference files.
# The build embeds models/demo/ into the `unigesture` binary (crates/ug-cli/src/demo.rs), so
# rebuild after running this. Takes about 80 minutes on a 2-core CPU; the sizes below can be
# overridden from the environment, e.g. MINUTES=2 RETARGET_STEPS=200 DIFFUSION_STEPS=500 for a
# quick trial.
set -euo pipefail
cd "$(dirname "$0")/.."

MINUTES=${MINUTES:-10}
RETARGET_STEPS=${RETARGET_STEPS:-1000}
DIFFUSION_STEPS=${DIFFUSION_STEPS:-4500}
RETARGET_PRESET=${RETARGET_PRESET:-tiny}
# Channels per skeleton node in the primal latent: 2 keeps the latent shared between the two
# skeletons (the skeleton probe of eval-retarget near chance); wider latents carry the skeleton.
LATENT_CHANNELS=${LATENT_CHANNELS:-2}
WORK=${WORK:-target/demo-work}
OUT=${OUT:-models/demo}

cargo build --release -p ug-cli
ug="${CARGO_TARGET_DIR:-target}/release/unigesture"

rm -rf "$WORK"
mkdir -p "$WORK"
"$ug" synth --profile zeggs --profile trinity --minutes "$MINUTES" --speech espeak --seed 1 --out "$WORK/synth"
"$ug" prepare --skeleton zeggs="$WORK/synth/zeggs" --skeleton trinity="$WORK/synth/trinity" --out "$WORK/corpus"
"$ug" train retarget --corpus "$WORK/corpus" --run "$WORK/retarget" --preset "$RETARGET_PRESET" \
    --steps "$RETARGET_STEPS" --batch 16 --checkpoint-every 200 --latent-channels "$LATENT_CHANNELS"
"$ug" eval-retarget --corpus "$WORK/corpus" --run "$WORK/retarget" || true
"$ug" encode --corpus "$WORK/corpus" --run "$WORK/retarget" --out "$WORK/latents"
"$ug" train diffusion --latents "$WORK/latents" --run "$WORK/diffusion" --preset small \
    --steps "$DIFFUSION_STEPS" --batch 32 --lr 5e-4 --checkpoint-every 500

# The few-step sampler: progressive distillation 16 → 8 → 4 trailing DDIM steps (about 15 min).
"$ug" train distill --run "$WORK/diffusion" --teacher-steps 16 --student-steps 4

# Install only what inference reads; the diffusion run finds its retargeting run at ../retarget.
rm -rf "$OUT"
mkdir -p "$OUT/retarget/stats" "$OUT/diffusion/distilled"
for f in config.toml meta.json skeletons.json weights.safetensors weights.toml losses.csv; do
    cp "$WORK/retarget/$f" "$OUT/retarget/"
done
cp "$WORK"/retarget/stats/*.safetensors "$OUT/retarget/stats/"
for f in config.toml meta.json weights.safetensors weights.toml audio_stats.safetensors x0_mean.safetensors losses.csv; do
    cp "$WORK/diffusion/$f" "$OUT/diffusion/"
done
for f in config.toml meta.json weights.safetensors weights.toml losses.csv; do
    cp "$WORK/diffusion/distilled/$f" "$OUT/diffusion/distilled/"
done
sed -i -e 's|^latents = .*|latents = "synthetic latents (not shipped; scripts/train_demo.sh)"|' "$OUT/diffusion/distilled/config.toml"
sed -i -e 's|^retarget_run = .*|retarget_run = "../retarget"|' \
    -e 's|^latents = .*|latents = "latents (not shipped)"|' \
    -e 's|^corpus = .*|corpus = "synthetic corpus (not shipped; scripts/train_demo.sh)"|' "$OUT/diffusion/config.toml"
sed -i -e 's|^corpus = .*|corpus = "synthetic corpus (not shipped; scripts/train_demo.sh)"|' "$OUT/retarget/config.toml"
du -sh "$OUT"
echo "installed the demo model in $OUT; rebuild to embed it"
