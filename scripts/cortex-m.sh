#!/usr/bin/env bash
# The generated policies on emulated Cortex-M cores (see cortex-m/README.md).
#
#   scripts/cortex-m.sh [check] [loop] [figures]     (default: check loop)
#
#   check    every codegen test tree and the firmware tree, compiled for the Cortex-M0
#            (thumbv6m-none-eabi, QEMU microbit) and the Cortex-M4F (thumbv7em-none-eabihf, QEMU
#            mps2-an386), run on their threshold probes and >= 100 000 random inputs; every output
#            must equal dtpo-core's interpreter bit for bit
#   loop     the firmware tree's act and act_fixed on the emulated M4F behind its UART, 100
#            closed-loop episodes each, every return bit-equal to dtpo-train eval
#   figures  bytes, instructions per call and wrong decisions, ours against emlearn's C (pip
#            installs emlearn 0.23.2 and scikit-learn 1.9.1 into target/cortex-m/venv)
#
# Compilers: a rustup toolchain that has the target (`rustup target add thumbv7em-none-eabihf
# thumbv6m-none-eabi`), else Debian's rustc 1.63 with rust-src ($DTPO_OLD_RUSTC, default
# /usr/bin/rustc), which builds `core` for the target once into target/cortex-m/sysroot.
# Needs arm-none-eabi-gcc with newlib and qemu-system-arm (apt-get install rustc rust-src
# gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=$ROOT/target/cortex-m
HARNESS=$ROOT/cortex-m
OLD_RUSTC=${DTPO_OLD_RUSTC:-/usr/bin/rustc}
EPISODES=${DTPO_CM_EPISODES:-100}
# Under -icount every instruction advances QEMU's virtual clock by 2^shift ns, so SysTick
# differences count instructions; the host tool (tests/examples/cortex_m/figures.rs) converts
# ticks with the same shift.
ICOUNT_SHIFT=8
shopt -s nullglob

die() { printf 'cortex-m.sh: %s\n' "$*" >&2; exit 1; }
step() { printf '\n==> %s\n' "$*"; }
need() { command -v "$1" > /dev/null || die "$1 not found ($2)"; }

need arm-none-eabi-gcc "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"
need qemu-system-arm "apt-get install qemu-system-arm"

# Per core: Rust target, the CPU for rustc and gcc, gcc's float ABI, QEMU machine, memory map.
declare -A TARGET=([m0]=thumbv6m-none-eabi [m4f]=thumbv7em-none-eabihf)
declare -A CPU=([m0]=cortex-m0 [m4f]=cortex-m4)
declare -A GCC_FLOAT=([m0]="-mfloat-abi=soft" [m4f]="-mfloat-abi=hard -mfpu=fpv4-sp-d16")
declare -A MACHINE=([m0]=microbit [m4f]=mps2-an386)
declare -A MEMORY=([m0]=memory-microbit.ld [m4f]=memory-mps2.ld)
declare -A RUSTC_CFG=([m0]="" [m4f]="--cfg cm_fpu")
CORES=(m0 m4f)

has_rustup_target() {
  command -v rustup > /dev/null && rustup target list --installed 2> /dev/null | grep -qx "$1"
}

# The rustc command for a core, in RUSTC_CMD: rustup's where it has the target, else Debian's
# with `core` (and an empty compiler_builtins, the routines coming from libgcc) built from
# rust-src once per compiler version.
declare -A RUSTC_CMD
setup_rustc() {
  local core=$1 target=${TARGET[$1]}
  if has_rustup_target "$target"; then
    RUSTC_CMD[$core]="rustc --target $target"
    echo "$core: rustup's $(rustc --version) with its $target standard library"
    return
  fi
  [ -x "$OLD_RUSTC" ] || die "no rustup target $target and no $OLD_RUSTC (apt-get install rustc rust-src, or rustup target add $target)"
  local sysroot src version
  sysroot=$("$OLD_RUSTC" --print sysroot)
  src=$sysroot/lib/rustlib/src/rust/library/core/src/lib.rs
  [ -f "$src" ] || die "$src not found (apt-get install rust-src)"
  version=$("$OLD_RUSTC" --version | tr -c 'a-zA-Z0-9.\n' '-')
  local lib=$OUT/sysroot/$version/$target
  if [ ! -f "$lib/libcompiler_builtins.rlib" ]; then
    echo "$core: building core for $target with $("$OLD_RUSTC" --version) (once; cached in ${lib#"$ROOT"/})"
    mkdir -p "$lib"
    RUSTC_BOOTSTRAP=1 "$OLD_RUSTC" --target "$target" --edition 2021 --crate-type rlib --crate-name core \
      -C opt-level=s -C panic=abort -C debuginfo=0 -C codegen-units=4 "$src" -o "$lib/libcore.rlib"
    RUSTC_BOOTSTRAP=1 "$OLD_RUSTC" --target "$target" --edition 2021 --crate-type rlib \
      --crate-name compiler_builtins -C panic=abort "$HARNESS/compiler_builtins.rs" -o "$lib/libcompiler_builtins.rlib"
  fi
  RUSTC_CMD[$core]="env RUSTC_BOOTSTRAP=1 $OLD_RUSTC --target $target -L $lib"
  echo "$core: $("$OLD_RUSTC" --version) with core from rust-src"
}

# rustc for a core with the flags every crate gets: the CPU, size optimization, no unwinding.
rustc_for() {
  local core=$1; shift
  # shellcheck disable=SC2086 # RUSTC_CMD and RUSTC_CFG are word lists
  ${RUSTC_CMD[$core]} --edition 2021 -C target-cpu="${CPU[$core]}" -C opt-level=s -C panic=abort \
    -C debuginfo=0 -C codegen-units=1 ${RUSTC_CFG[$core]} "$@"
}

build_rt() {
  local core=$1
  mkdir -p "$OUT/rt/$core"
  rustc_for "$core" --crate-type rlib --crate-name cm_rt "$HARNESS/rt.rs" -o "$OUT/rt/$core/libcm_rt.rlib"
}

# build_elf CORE CASE_DIR HARNESS(check|uart) BUILD_DIR: BUILD_DIR/harness.elf from the case's
# policy.rs (ours) or c-flags (emlearn's C, generated into CASE_DIR/../emlearn).
build_elf() {
  local core=$1 case_dir=$2 harness=$3 dir=$4
  mkdir -p "$dir"
  local externs=(--extern "cm_rt=$OUT/rt/$core/libcm_rt.rlib") objects=() extra=()
  # A case may build its crates at another opt-level (the later -C opt-level wins).
  [ ! -f "$case_dir/rustc-flags" ] || read -r -a extra < "$case_dir/rustc-flags"
  if [ -f "$case_dir/policy.rs" ]; then
    DTPO_CM_POLICY=$case_dir/policy.rs rustc_for "$core" "${extra[@]}" --crate-type rlib --crate-name policy \
      "$HARNESS/policy.rs" -o "$dir/libpolicy.rlib"
    externs+=(--extern "policy=$dir/libpolicy.rlib")
  fi
  if [ -f "$case_dir/c-flags" ]; then
    local cflags
    read -r -a cflags < "$case_dir/c-flags"
    # shellcheck disable=SC2086 # GCC_FLOAT is a word list
    arm-none-eabi-gcc -mcpu="${CPU[$core]}" -mthumb ${GCC_FLOAT[$core]} -Os -std=c99 -Wall -Werror \
      -ffunction-sections -fdata-sections -I "$case_dir/../emlearn" "${cflags[@]}" \
      -c "$HARNESS/emlearn_shim.c" -o "$dir/emlearn.o"
    objects+=("$dir/emlearn.o")
  fi
  DTPO_CM_CASE=$case_dir/case.rs rustc_for "$core" "${extra[@]}" --crate-type staticlib --crate-name "cm_$harness" \
    "${externs[@]}" "$HARNESS/$harness.rs" -o "$dir/libharness.a"
  # shellcheck disable=SC2086 # GCC_FLOAT is a word list
  arm-none-eabi-gcc -mcpu="${CPU[$core]}" -mthumb ${GCC_FLOAT[$core]} -nostartfiles \
    -T "$HARNESS/${MEMORY[$core]}" -T "$HARNESS/link.ld" -Wl,--gc-sections -Wl,--no-warn-execstack \
    "${objects[@]}" "$dir/libharness.a" -lm -lc -lgcc -o "$dir/harness.elf"
}

# run_check CORE CASE_DIR RUN_DIR: the harness on every *.in of the case, under -icount.
run_check() {
  local core=$1 case_dir=$2 dir=$3 f
  rm -f "$dir"/*.in "$dir"/*.out "$dir"/*.ticks
  for f in "$case_dir"/*.in; do ln -s "$f" "$dir/"; done
  if ! (cd "$dir" && timeout 900 qemu-system-arm -M "${MACHINE[$core]}" -display none -monitor none \
        -serial null -semihosting-config enable=on,target=native -icount shift=$ICOUNT_SHIFT,sleep=off \
        -kernel harness.elf); then
    die "$core: ${case_dir#"$ROOT"/}: the harness failed under QEMU (${dir#"$ROOT"/})"
  fi
}

HOST=$ROOT/target/debug/examples/cortex_m
PREPARED=0
# The case directories, afresh (a tree dropped from the corpus must not linger), once per run.
prepare_cases() {
  [ "$PREPARED" = 0 ] || return 0
  rm -rf "$OUT/checks/cases"
  "$HOST" prepare-checks "$OUT/checks/cases"
  PREPARED=1
}
build_host() {
  step "host side (dtpo-tests example cortex_m: the interpreter, the codegen corpus, the loop)"
  cargo build -q -p dtpo-tests --example cortex_m
}

do_check() {
  step "check: the codegen corpus and the firmware tree on both cores, bit for bit"
  prepare_cases
  local core case_dir name start=$SECONDS
  for core in "${CORES[@]}"; do
    for case_dir in "$OUT"/checks/cases/*/; do
      case_dir=${case_dir%/}
      name=$(basename "$case_dir")
      build_elf "$core" "$case_dir" check "$OUT/checks/$core/$name"
      run_check "$core" "$case_dir" "$OUT/checks/$core/$name"
      "$HOST" compare "$case_dir" "$OUT/checks/$core/$name" "$core ($(basename "${TARGET[$core]}"), QEMU ${MACHINE[$core]}): $name"
    done
  done
  echo "check: $((SECONDS - start)) s"
}

do_loop() {
  step "loop: the firmware tree's policy on the emulated Cortex-M4F behind its UART, $EPISODES episodes"
  local case_dir=$OUT/checks/cases/firmware dir=$OUT/loop
  prepare_cases > /dev/null
  build_elf m4f "$case_dir" uart "$dir"
  local fn start=$SECONDS
  for fn in act act_fixed; do
    # The serial port is QEMU's stdin/stdout; the harness's semihosting console (its error
    # messages) goes to a file, so that it cannot garble the frames.
    if ! "$HOST" fly firmware-example/tree.json "$EPISODES" "$fn" -- timeout 600 qemu-system-arm -M mps2-an386 \
      -display none -monitor none -serial stdio -chardev "file,id=semi,path=$dir/console-$fn.txt" \
      -semihosting-config enable=on,target=native,chardev=semi -kernel "$dir/harness.elf"; then
      cat "$dir/console-$fn.txt" >&2 || true
      die "loop: $fn failed on the emulated M4F"
    fi
  done
  echo "loop: $((SECONDS - start)) s"
}

do_figures() {
  step "figures: ours and emlearn 0.23.2 on both cores"
  # emlearn_c.py replaces a fitted tree's arrays through scikit-learn's pickling interface, which
  # changes between releases: the versions it was written against.
  local venv=$OUT/venv requirements="emlearn==0.23.2 scikit-learn==1.9.1"
  if [ "$(cat "$venv/requirements.txt" 2> /dev/null)" != "$requirements" ]; then
    need python3 "the figures need Python 3 with venv"
    rm -rf "$venv"
    python3 -m venv "$venv"
    # shellcheck disable=SC2086 # a word list
    "$venv/bin/pip" install -q $requirements
    echo "$requirements" > "$venv/requirements.txt"
  fi
  local dir=$OUT/figures tree core case_dir variant
  rm -rf "$dir"
  "$HOST" prepare-figures "$dir"
  for tree in "$dir"/*/; do
    tree=${tree%/}
    "$venv/bin/python" "$HARNESS/emlearn_c.py" "$tree/emlearn-tree.json" "$tree/emlearn" > /dev/null
  done
  for core in "${CORES[@]}"; do
    for case_dir in "$dir"/*/*/; do
      case_dir=${case_dir%/}
      [ -f "$case_dir/case.rs" ] || continue
      variant=${case_dir#"$dir"/}
      build_elf "$core" "$case_dir" check "$dir/$core/$variant"
      run_check "$core" "$case_dir" "$dir/$core/$variant"
    done
  done
  "$HOST" figures "$dir"
}

jobs=("$@")
[ ${#jobs[@]} -gt 0 ] || jobs=(check loop)
for job in "${jobs[@]}"; do
  case $job in check | loop | figures) ;; *) die "unknown job '$job' (check, loop, figures)" ;; esac
done

step "compilers"
for core in "${CORES[@]}"; do setup_rustc "$core"; build_rt "$core"; done
if has_rustup_target thumbv7em-none-eabihf; then
  step "the firmware's controller library for thumbv7em-none-eabihf (rustup target)"
  cargo build -q -p firmware-example --target thumbv7em-none-eabihf --lib --release
else
  echo "(no rustup target thumbv7em-none-eabihf: the firmware-example library build for it is skipped;"
  echo " rustc 1.63 cannot build the edition-2024 workspace, so only the generated policy runs here)"
fi
build_host
for job in "${jobs[@]}"; do "do_$job"; done
