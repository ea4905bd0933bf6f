#!/usr/bin/env bash
# The observer-gain study under realistic sensing (docs/sensors.md):
# paper.ron's walk with ideal sensing (`sensors: ()`) and with the sensors of
# scenarios/paper-noise.ron, without the observer and with it at
# c = 50, 100, 200, 500, for each seed given. Every variant is generated from
# scenarios/paper-noise.ron and scenarios/paper-noise-no-ndo.ron (only the
# name, the gain, the seed and, for "ideal", the sensors section change) and
# kept in OUT/scenarios/ beside its outputs; the table is OUT/table.md.
#
#   cargo build --release -p xtask
#   scripts/sensor-study.sh                 # seed 0, both sensings, all gains
#   SEEDS="0 1 2" scripts/sensor-study.sh   # more seeds (ideal runs once)
#   JOBS=2 scripts/sensor-study.sh          # runs in parallel
#
# Environment: XTASK (default ./target/release/xtask), OUT (out/sensor-study),
# SEEDS ("0"), GAINS ("50 100 200 500"), JOBS (1), BACKEND (the scenario's).
set -euo pipefail
cd "$(dirname "$0")/.."
XTASK=${XTASK:-./target/release/xtask}
OUT=${OUT:-out/sensor-study}
SEEDS=${SEEDS:-0}
GAINS=${GAINS:-50 100 200 500}
JOBS=${JOBS:-1}
BACKEND=${BACKEND:-}
[ -x "$XTASK" ] || { echo "no $XTASK: run cargo build --release -p xtask first" >&2; exit 2; }
command -v jq >/dev/null || { echo "jq is needed for the table" >&2; exit 2; }
mkdir -p "$OUT/scenarios"

# variant NAME SOURCE GAIN SEED SENSING -> OUT/scenarios/NAME.ron
variant() {
    local name=$1 src=$2 gain=$3 seed=$4 sensing=$5 f="$OUT/scenarios/$1.ron"
    sed -E -e "s/^(    name: )\"[^\"]*\"/\1\"$name\"/" \
        -e "s/Paper\(gain: [0-9.]+\)/Paper(gain: $gain.0)/" \
        -e "s/^(    seed: )[0-9]+/\1$seed/" "$src" > "$f"
    if [ "$sensing" = ideal ]; then
        # drop the sensors section, keep an empty one: ideal sensing, logged
        sed -i -e '/^    sensors: (/,/^    ),/d' "$f"
        sed -i -e '$ d' "$f"
        printf '    sensors: (),\n)\n' >> "$f"
    fi
    echo "$name"
}

runs=()
for seed in $SEEDS; do
    for sensing in ideal noise; do
        # ideal sensing draws no noise: one seed is enough
        if [ "$sensing" = ideal ] && [ "$seed" != "$(echo $SEEDS | cut -d' ' -f1)" ]; then continue; fi
        tag=$sensing; [ "$sensing" = noise ] && tag="noise-s$seed"
        runs+=("$(variant "$tag-no-ndo" scenarios/paper-noise-no-ndo.ron 200 "$seed" "$sensing")")
        for c in $GAINS; do
            runs+=("$(variant "$tag-c$c" scenarios/paper-noise.ron "$c" "$seed" "$sensing")")
        done
    done
done

walk() {
    local name=$1
    local extra=()
    [ -n "$BACKEND" ] && extra=(--backend "$BACKEND")
    "$XTASK" walk --scenario "$OUT/scenarios/$name.ron" --out "$OUT/$name" \
        --quiet --no-report --no-compare "${extra[@]}" > "$OUT/$name.txt" 2>&1 \
        || { echo "$name: xtask failed, see $OUT/$name.txt" >&2; return 1; }
    echo "done $name"
}
export -f walk
export XTASK OUT BACKEND
printf '%s\n' "${runs[@]}" | xargs -P "$JOBS" -I{} bash -c 'walk {}'

{
    echo "| run | status | steps | RMS [deg] | max [deg] | peak τ over every plant step [N m] (ankle, st. knee, st. hip, sw. hip, sw. knee) | τ RMS [N m] (mean of 5) | chatter RMS Δτ [N m] (all) | chatter per actuator [N m] | rate error RMS [rad/s] | NDO error RMS [N m] | contact viol. | sat. steps | fall reason |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    for name in "${runs[@]}"; do
        jq -r --arg n "$name" '
          def f(d): if . == null then "–" else (. * pow(10; d) | round / pow(10; d) | tostring) end;
          def v(d): map(f(d)) | join(", ");
          "| \($n) | \(.status) | \(.steps_completed)/\(.steps_planned) | \(.rms_tracking_error_deg_all | f(3)) | \(.max_tracking_error_deg | f(3)) | \(.sensing.torque_peak_nm | v(1)) | \(.sensing.torque_rms_nm | (add / length) | f(2)) | \(.sensing.torque_chatter_rms_nm_all | f(3)) | \(.sensing.torque_chatter_rms_nm | v(3)) | \(.sensing.rate_error_rms_rad_s | f(4)) | \(.disturbance_estimate_rms_error_nm | f(2)) | \(.contact_violations) | \(.torque_saturation_count) | \(.fall_reason // "") |"' \
          "$OUT/$name/summary.json"
    done
} > "$OUT/table.md"
cat "$OUT/table.md"
