#!/usr/bin/env bash
# Regenerates every committed figure and table of the documentation from a release build:
#   docs/figures/{paper,paper-table1,sharp-table1}/   figures and table.md of plant compare
#   README.md, docs/results.md                        the tables between their BEGIN/END marks
#   docs/figures/sweep-{default,coupled}/             report.md and figures of plant sweep
#   docs/microcontroller.md                           instructions per tick under QEMU
#                                                     (docs/mcu-table.sh)
# Usage: docs/regenerate.sh [--no-sweep] [--no-mcu]   (the sweeps take a few minutes on 2
# cores, the QEMU runs about ten; --no-mcu where qemu-system-arm or the Cortex-M target is
# missing)
# tests/tests/suite/docs.rs checks the tables against the code, so a stale one fails the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
sweep=1
mcu=1
for a in "$@"; do
  case $a in
    --no-sweep) sweep=0 ;;
    --no-mcu) mcu=0 ;;
    *) echo "usage: docs/regenerate.sh [--no-sweep] [--no-mcu]" >&2; exit 2 ;;
  esac
done
cargo build --release -q -p plant
plant=target/release/plant
work=out/regenerate
rm -rf "$work"
mkdir -p "$work"

"$plant" compare --all --out "$work/compare-all" > "$work/compare-all.log"

# Every figure of `paper`, the path and surge of the two Table 1 scenarios, and their tables.
copy() { # scenario files...
  local sc=$1; shift
  mkdir -p "docs/figures/$sc"
  for f in "$@" table.md; do cp "$work/compare-all/$sc/$f" "docs/figures/$sc/$f"; done
}
copy paper path.png surge.png cross_track.png heading.png added_resistance.png
copy paper-table1 path.png surge.png
copy sharp-table1 path.png surge.png

# Replaces the lines between <!-- BEGIN name ... --> and <!-- END name --> of a file.
splice() { # file name table
  local file=$1 name=$2 table=$3
  grep -q "<!-- BEGIN $name" "$file" || { echo "no BEGIN $name mark in $file" >&2; exit 1; }
  awk -v name="$name" -v table="$table" '
    $0 ~ "<!-- BEGIN " name { print; while ((getline line < table) > 0) print line; skip = 1; next }
    $0 ~ "<!-- END " name { skip = 0 }
    !skip { print }' "$file" > "$file.new"
  mv "$file.new" "$file"
}
splice README.md headline "$work/compare-all/headline.md"
splice docs/results.md results "$work/compare-all/results.md"

if [ "$sweep" = 1 ]; then
  for spec in default coupled; do
    "$plant" sweep --spec "$spec" --out "$work/sweep-$spec" > "$work/sweep-$spec.log"
    mkdir -p "docs/figures/sweep-$spec"
    cp "$work/sweep-$spec"/report.md "$work/sweep-$spec"/*.png "docs/figures/sweep-$spec/"
  done
fi
if [ "$mcu" = 1 ]; then
  docs/mcu-table.sh > "$work/mcu-table.log"
fi
echo "regenerated: docs/figures, the tables of README.md, docs/results.md and docs/microcontroller.md (log and runs in $work)"
