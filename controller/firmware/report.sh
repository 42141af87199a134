#!/usr/bin/env bash
# The figures a porter needs: builds the firmware, runs it under QEMU (deterministic
# -icount), and prints the controller's RAM, the step's stack, instructions per tick and the
# flash sections. Usage: controller/firmware/report.sh
set -euo pipefail
cd "$(dirname "$0")"
cargo build --release --quiet
elf=target/thumbv7em-none-eabihf/release/firmware
echo "== flash and RAM sections of $elf"
readelf -S -W "$elf" | sed 's/^ *\[ *[0-9]*\]//' | while read -r name _type _addr _off size _rest; do
  case "$name" in
    .vector_table|.text|.rodata|.data|.bss|.uninit) printf "%-14s %8d B\n" "$name" "$((16#$size))" ;;
  esac
done
echo "== on the emulated Cortex-M4F (qemu-system-arm -machine mps2-an386 -icount shift=0)"
timeout 600 cargo run --release --quiet
