#!/usr/bin/env bash
# Checks that Blender's BVH importer reads our files as we do: same bone count, same frame count,
# same joint positions. Needs Blender (Debian: apt-get install blender) and a release build.
#   scripts/blender_check.sh FILE.bvh [FILE.bvh ...]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${UNIGESTURE:-$here/../target/release/unigesture}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
status=0
for file in "$@"; do
  frames=$("$bin" bvh info --json "$file" | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["frames"])')
  "$bin" bvh positions "$file" --frames "0,$((frames / 2)),$((frames - 1))" > "$tmp/ref.json"
  line=$(blender -b --factory-startup --python "$here/blender_check.py" -- "$file" "$tmp/ref.json" 2>/dev/null | grep '^BLENDER_CHECK ' | cut -d' ' -f2-)
  echo "$line"
  python3 - "$line" "$frames" <<'PY' || status=1
import json, sys
r = json.loads(sys.argv[1]); frames = int(sys.argv[2])
# Blender evaluates poses in float32: 5e-3 cm is its rounding over a 2 m body.
ok = r["bones"] == r["joints"] and r["frames"] == frames and r["max_position_error_cm"] < 5e-3
print(("ok  " if ok else "FAIL") + f" {r['file']}: {r['bones']} bones / {r['joints']} joints, {r['frames']} / {frames} frames, max error {r['max_position_error_cm']:.2e} cm")
sys.exit(0 if ok else 1)
PY
done
exit $status
