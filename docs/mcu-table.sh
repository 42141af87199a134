#!/usr/bin/env bash
# Regenerates docs/microcontroller.md's table of instructions per tick on the emulated
# Cortex-M4F (between its <!-- BEGIN mcu-ticks --> and <!-- END mcu-ticks --> marks): every
# built-in scenario with MBD, SMPC and the coupled MPC, in lockstep through QEMU
# (plant hil --link qemu, f32), each run checked byte-identical to plant simulate
# --precision f32 of the same scenario. Needs qemu-system-arm, the thumbv7em-none-eabihf
# target and a few minutes (the coupled runs are most of it).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p plant -p shm-bridge
(cd controller/firmware && cargo build --release -q)
plant=target/release/plant
fw=controller/firmware/target/thumbv7em-none-eabihf/release/node
work=out/mcu-table
rm -rf "$work"
mkdir -p "$work"
table=$work/table.md
{
  echo "| scenario | controller | p50 | p99 | max (tick) |"
  echo "|---|---|---|---|---|"
} > "$table"
for sc in $("$plant" scenarios | awk '{print $1}'); do
  for c in mbd smpc coupled; do
    d=$work/$sc-$c
    "$plant" simulate --scenario "$sc" --controller "$c" --precision f32 --out "$d/sim" > /dev/null
    # The deadline is a verdict on time, not on the controller: a coupled tick under QEMU on
    # a loaded machine can take longer than the default.
    "$plant" hil --scenario "$sc" --controller "$c" --mode lockstep --link qemu --firmware "$fw" \
      --deadline-ms 60000 --out "$d/hil" > "$d/hil.log" 2>&1 || { cat "$d/hil.log"; exit 1; }
    cmp -s "$d/sim/trajectory.csv" "$d/hil/trajectory.csv" \
      || { echo "$sc $c: QEMU's run differs from simulate --precision f32" >&2; exit 1; }
    python3 - "$d/hil/summary.json" "$sc" "$c" >> "$table" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
t = s["ipc"]["target_cost"]
name = {"mbd": "MBD", "smpc": "SMPC", "coupled": "Coupled"}[sys.argv[3]]
print(f"| {sys.argv[2]} | {name} | {t['p50']:,} | {t['p99']:,} | {t['max']:,} ({t['max_tick']}) |")
PY
    echo "$sc $c: $(tail -1 "$table")"
  done
done
file=docs/microcontroller.md
grep -q "<!-- BEGIN mcu-ticks" "$file" || { echo "no BEGIN mcu-ticks mark in $file" >&2; exit 1; }
awk -v table="$table" '
  /<!-- BEGIN mcu-ticks/ { print; while ((getline line < table) > 0) print line; skip = 1; next }
  /<!-- END mcu-ticks/ { skip = 0 }
  !skip { print }' "$file" > "$file.new"
mv "$file.new" "$file"
echo "-> $file"
