#!/usr/bin/env bash
# The main job, end to end, on the embedded default.
# Today: evaluates the hand-written seed tree on the host and flies it in the freestanding firmware.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build -p firmware-example --profile firmware --features freestanding
./target/firmware/firmware
