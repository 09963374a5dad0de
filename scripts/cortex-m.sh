#!/usr/bin/env bash
# The firmware and the generated policies on emulated Cortex-M cores (docs/cortex-m.md,
# cortex-m/README.md).
#
#   scripts/cortex-m.sh [check] [fly] [sizes] [figures]     (default: check fly)
#
#   check    every codegen test tree and the firmware tree, compiled for the Cortex-M0
#            (thumbv6m-none-eabi, QEMU microbit) and the Cortex-M4F (thumbv7em-none-eabihf, QEMU
#            mps2-an386), run on their threshold probes and >= 100 000 random inputs; every output
#            must equal dtpo-core's interpreter bit for bit (the policy alone, built by rustc 1.63)
#   fly      the whole firmware (firmware-example/cortex-m: cargo, cortex-m-rt; its profile `fly`, the
#            release profile without LTO, built beside the check) in QEMU, flown by
#            `dtpo-train fly --qemu` over the UART, $DTPO_CM_EPISODES (100) episodes per build,
#            every return bit-equal to dtpo-train eval: Pendulum act and act_fixed on M4F and M0,
#            the planar arm on the M4F, CartPole on the M0; then 10 % corrupted frames on both
#   sizes    the whole firmware's flash, RAM, peak stack and instructions per control step
#   figures  the policy's bytes, instructions per call and wrong decisions, ours against
#            emlearn's C (pip installs emlearn 0.23.2 and scikit-learn 1.9.1 into
#            target/cortex-m/venv)
#
# Compilers. The firmware: Debian's Rust 1.96 (rustc-web, cargo-web, rust-web-src), which
# conflicts with Debian's rustc package, so its debs are fetched with `apt-get download` and
# unpacked into target/cortex-m/rust-1.96 (its runtime libraries libllvm22 and libgit2-1.5 are
# ordinary packages), run with --sysroot there, and RUSTC_BOOTSTRAP=1 for -Zbuild-std=core. The
# check: a rustup toolchain that has the target (`rustup target add thumbv7em-none-eabihf
# thumbv6m-none-eabi`), else Debian's rustc 1.63 with rust-src ($DTPO_OLD_RUSTC, default
# /usr/bin/rustc), which builds `core` for the target once into target/cortex-m/sysroot.
# Needs arm-none-eabi-gcc with newlib and qemu-system-arm (apt-get install rustc rust-src
# gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm libllvm22 libgit2-1.5).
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

# The Rust 1.96 toolchain of the firmware builds, unpacked once into $NEW_RUST (see the top).
NEW_RUST=$OUT/rust-1.96
NEW_RUST_VERSION=1.96.0+dfsg1-1~deb12u2
NEW_RUST_DEBS=(rustc-web cargo-web rust-web-src libstd-rust-web-dev libstd-rust-web-1.96)
NEW_RUST_LIB=$NEW_RUST/usr/lib/x86_64-linux-gnu
setup_new_rust() {
  if [ ! -x "$NEW_RUST/usr/bin/cargo" ]; then
    echo "unpacking Debian's Rust $NEW_RUST_VERSION into ${NEW_RUST#"$ROOT"/} (once)"
    local debs=$OUT/debs pkg
    rm -rf "$debs" "$NEW_RUST.tmp" && mkdir -p "$debs" "$NEW_RUST.tmp"
    (cd "$debs" && apt-get download -q "${NEW_RUST_DEBS[@]/%/=$NEW_RUST_VERSION}") \
      || die "apt-get download ${NEW_RUST_DEBS[*]} failed (apt-get update first?)"
    for pkg in "$debs"/*.deb; do dpkg-deb -x "$pkg" "$NEW_RUST.tmp"; done
    rm -rf "$NEW_RUST" "$debs" && mv "$NEW_RUST.tmp" "$NEW_RUST"
  fi
  # Its built-in sysroot is /usr (Debian's layout): point it at the unpacked one.
  printf '#!/bin/sh\nLD_LIBRARY_PATH=%s${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH} exec %s --sysroot %s "$@"\n' \
    "$NEW_RUST_LIB" "$NEW_RUST/usr/bin/rustc" "$NEW_RUST/usr" > "$NEW_RUST/rustc"
  chmod +x "$NEW_RUST/rustc"
  "$NEW_RUST/rustc" --version > /dev/null || die "$NEW_RUST/rustc does not run (apt-get install libllvm22)"
}

# fw_cargo DIR ARGS...: cargo 1.96 in the firmware's workspace, target directory $OUT/fw/DIR.
FW=$ROOT/firmware-example/cortex-m
fw_cargo() {
  local dir=$1
  shift
  (cd "$FW" && RUSTC_BOOTSTRAP=1 RUSTC=$NEW_RUST/rustc CARGO_TARGET_DIR=$OUT/fw/$dir \
    LD_LIBRARY_PATH=$NEW_RUST_LIB "$NEW_RUST/usr/bin/cargo" "$@")
}

# The firmware builds that fly: name, core, features, the tree it flies, the seed of its start
# states.
BUILDS=(
  "m4f-pendulum-act m4f - firmware-example/tree.json 3"
  "m4f-pendulum-act_fixed m4f fixed-policy firmware-example/tree.json 3"
  "m4f-planar-arm m4f arm examples/planar-arm/tree.json 1"
  "m0-pendulum-act m0 - firmware-example/tree.json 3"
  "m0-pendulum-act_fixed m0 fixed-policy firmware-example/tree.json 3"
  "m0-cartpole m0 cartpole firmware-example/cartpole/tree.json 3"
)
# Flown again with a tenth of the frames corrupted.
NOISY=(m4f-pendulum-act m4f-pendulum-act_fixed m0-pendulum-act m0-pendulum-act_fixed m0-cartpole)
declare -A BIN=([m0]=microbit [m4f]=mps2-an386)

# build_fw PROFILE NAME CORE FEATURES [MORE-FEATURES]: $OUT/bin/NAME.elf. Profile `release` (what
# ships, and what `sizes` measures: fat LTO, one codegen unit) builds in one target directory per
# core; `fly` (the same without LTO, firmware-example/cortex-m/Cargo.toml) in one for both, so
# that the build scripts' host dependencies (syn, serde_derive, dtpo-codegen...), about half of a
# cold build, compile once.
build_fw() {
  local profile=$1 name=$2 core=$3 features=$4 more=${5:-} feat dir
  feat=$(echo "${features#-},$more" | sed 's/^,//; s/,$//')
  dir=$core
  [ "$profile" = release ] || dir=$profile
  fw_cargo "$dir" build -q --profile "$profile" --bin "${BIN[$core]}" --target "${TARGET[$core]}" \
    -Zbuild-std=core -Zbuild-std-features=compiler-builtins-mem ${feat:+--features "$feat"} || return 1
  mkdir -p "$OUT/bin"
  cp "$OUT/fw/$dir/${TARGET[$core]}/$profile/${BIN[$core]}" "$OUT/bin/$name.elf"
}

# build_flown: every build of BUILDS in the `fly` profile, one core after the other (one target
# directory: the second core reuses the first's host artifacts; cargo keeps both host cores busy).
# Each core's exit status goes to $OUT/fly-build.CORE.rc as soon as its builds are done, so that
# its flights can start while the other core's firmware still builds.
build_flown() {
  local core line name c features rc start=$SECONDS
  rm -f "$OUT"/fly-build.*.rc
  for core in "${CORES_FLOWN[@]}"; do
    rc=0
    for line in "${BUILDS[@]}"; do
      read -r name c features _ <<< "$line"
      if [ "$c" = "$core" ]; then build_fw fly "$name" "$c" "$features" || { rc=1; break; }; fi
    done
    echo "the $core firmware builds: done at $((SECONDS - start)) s"
    echo $rc > "$OUT/fly-build.$core.rc"
    [ $rc = 0 ] || return 1
  done
  echo "the firmware builds: $((SECONDS - start)) s"
}
# The M4F's first: its flights sleep in `wfi` between bytes, so they fly beside the M0's builds
# at little cost; the M0's poll.
CORES_FLOWN=(m4f m0)
FLY_BUILD_PID=

DTPO_TRAIN=$ROOT/target/debug/dtpo-train
PLANAR_ARM=$ROOT/target/debug/planar-arm
do_fly() {
  step "fly: the whole firmware on the emulated M4F and M0 over the UART, $EPISODES episodes per build"
  local start=$SECONDS line name core features tree seed c
  [ -n "$FLY_BUILD_PID" ] || build_flown
  # The flights wait on QEMU's UART more than they compute (the M4F firmware sleeps in `wfi`
  # between bytes; the M0's polls), so they run side by side; each writes its own log. Then each
  # again, shorter, with a tenth of the frames damaged on the way (as the x86 firmware's test
  # does): every intact frame must still be answered with the policy's command. A core's flights
  # start as soon as its firmware is built.
  local pids=() logs=() names=() noisy=()
  for c in "${CORES_FLOWN[@]}"; do
    while [ ! -f "$OUT/fly-build.$c.rc" ]; do
      kill -0 "$FLY_BUILD_PID" 2> /dev/null || break
      sleep 1
    done
    if [ "$(cat "$OUT/fly-build.$c.rc" 2> /dev/null)" != 0 ]; then
      wait "${pids[@]}" 2> /dev/null || true
      cat "$OUT/fly-build.log" 2> /dev/null || true
      die "fly: a firmware build failed"
    fi
    for line in "${BUILDS[@]}"; do
      read -r name core features tree seed <<< "$line"
      [ "$core" = "$c" ] || continue
      names+=("$name") noisy+=(0) logs+=("$OUT/bin/$name.fly.txt")
      if [ "$features" = arm ]; then
        # The arm is not a registered plant: its own binary flies it, through the same rig.
        "$PLANAR_ARM" fly --qemu "${MACHINE[$core]}" --episodes "$EPISODES" "$OUT/bin/$name.elf" "$tree" \
          > "${logs[-1]}" 2>&1 &
      else
        "$DTPO_TRAIN" fly --qemu "${MACHINE[$core]}" --firmware "$OUT/bin/$name.elf" --tree "$tree" \
          --episodes "$EPISODES" --seed "$seed" > "${logs[-1]}" 2>&1 &
      fi
      pids+=($!)
      if [[ " ${NOISY[*]} " == *" $name "* ]]; then
        names+=("$name noise") noisy+=(1) logs+=("$OUT/bin/$name.noise.txt")
        "$DTPO_TRAIN" fly --qemu "${MACHINE[$core]}" --firmware "$OUT/bin/$name.elf" --tree "$tree" \
          --episodes 10 --seed "$seed" --noise 0.1 > "${logs[-1]}" 2>&1 &
        pids+=($!)
      fi
    done
  done
  if [ -n "$FLY_BUILD_PID" ]; then
    wait "$FLY_BUILD_PID" || { cat "$OUT/fly-build.log"; die "fly: a firmware build failed"; }
    cat "$OUT/fly-build.log"
    FLY_BUILD_PID=
  fi
  local i failed=0
  for i in "${!pids[@]}"; do
    if ! wait "${pids[$i]}"; then failed=1; fi
    printf '%-30s %s\n' "${names[$i]}" "$(cat "${logs[$i]}")"
    if [ "${noisy[$i]}" = 0 ]; then
      grep -q '"matches_eval_bit_for_bit":true\|bit for bit: true' "${logs[$i]}" || failed=1
    else
      grep -q '"missed_good_frames":0,' "${logs[$i]}" || failed=1
      if grep -q '"corrupted_frames":0,' "${logs[$i]}"; then failed=1; fi
    fi
  done
  [ $failed = 0 ] || die "fly: a firmware's returns differ from dtpo-train eval's, a good frame went unanswered after corruption, or a flight failed"
  echo "fly: $((SECONDS - start)) s"
}

# The whole firmware's figures. Flash = .vector_table + .text + .rodata + .data, RAM = .data +
# .bss (+ the stack, measured): arm-none-eabi-size of the UART builds. The policy's share: the
# same firmware with the 3-split policy of scripts/baseline-policy.tree.json subtracted.
# Instructions per control step and the peak stack: the `measure` build replays 10 recorded
# episodes (dtpo-train fly --record against the x86 firmware) under -icount.
declare -A SYSTICK_HZ=([m0]=16000000 [m4f]=25000000)
section() { arm-none-eabi-size -A "$1" | awk -v s="$2" '$1 == s { n = $2 } END { print n + 0 }'; }
flash() { echo $(($(section "$1" .vector_table) + $(section "$1" .text) + $(section "$1" .rodata) + $(section "$1" .data))); }
ram() { echo $(($(section "$1" .data) + $(section "$1" .bss))); }
# instructions TICKS CORE [DIVISOR]: SysTick ticks under -icount as instructions.
instructions() {
  awk -v t="$1" -v hz="${SYSTICK_HZ[$2]}" -v s=$ICOUNT_SHIFT -v n="${3:-1}" 'BEGIN { printf "%.0f", t / n * 1e9 / hz / 2 ^ s }'
}
do_sizes() {
  step "sizes: the whole firmware's flash, RAM, stack and instructions per control step"
  local dir=$OUT/sizes core variant features name log
  rm -rf "$dir" && mkdir -p "$dir"
  cargo build -q -p firmware-example --profile firmware --features freestanding
  "$DTPO_TRAIN" fly --firmware "$ROOT/target/firmware/firmware" --tree firmware-example/tree.json --episodes 10 \
    --seed 3 --record "$dir/frames.bin" > /dev/null
  cargo run -q -p dtpo-codegen -- scripts/baseline-policy.tree.json -o "$dir/three-split.rs"
  printf '%-4s %-9s %6s %6s %6s %6s %6s %6s %6s %6s %6s\n' core policy flash RAM stack \
    "Δflash" "Δram" .text .rodata instr max
  for core in m4f m0; do
    for variant in act act_fixed; do
      features=-
      [ "$variant" = act_fixed ] && features=fixed-policy
      name=$core-$variant
      build_fw release "$name" "$core" "$features"
      DTPO_POLICY=$dir/three-split.rs build_fw release "$name-base" "$core" "$features"
      DTPO_FRAMES=$dir/frames.bin build_fw release "$name-measure" "$core" "$features" measure
      log=$dir/$name-measure.txt
      timeout 300 qemu-system-arm -M "${MACHINE[$core]}" -display none -monitor none -serial null \
        -semihosting-config enable=on,target=native -icount shift=$ICOUNT_SHIFT,sleep=off \
        -kernel "$OUT/bin/$name-measure.elf" > "$log" || die "sizes: $name: the measuring build failed"
      local steps ticks max_ticks stack_used errors
      steps=$(grep -o 'steps=[0-9]*' "$log" | cut -d= -f2)
      ticks=$(grep -o ' ticks=[0-9]*' "$log" | cut -d= -f2)
      max_ticks=$(grep -o 'max_ticks=[0-9]*' "$log" | cut -d= -f2)
      stack_used=$(grep -o 'stack_used=[0-9]*' "$log" | cut -d= -f2)
      errors=$(grep -o 'errors=[0-9]*' "$log" | cut -d= -f2)
      [ "$errors" = 0 ] || die "sizes: $name: the replayed frames were refused ($errors errors)"
      local elf=$OUT/bin/$name.elf base=$OUT/bin/$name-base.elf
      printf '%-4s %-9s %6d %6d %6d %6d %6d %6d %6d %6s %6s\n' "$core" "$variant" "$(flash "$elf")" "$(ram "$elf")" \
        "$stack_used" $(($(flash "$elf") - $(flash "$base"))) $(($(ram "$elf") - $(ram "$base"))) \
        "$(section "$elf" .text)" "$(section "$elf" .rodata)" "$(instructions "$ticks" "$core" "$steps")" \
        "$(instructions "$max_ticks" "$core")"
      arm-none-eabi-nm -S --size-sort -C "$elf" | tail -12 > "$dir/$name.symbols.txt"
    done
  done
  echo "(bytes; flash = .vector_table+.text+.rodata+.data, RAM = .data+.bss, stack = peak, measured by"
  echo " painting; Δ = minus the same firmware with a 3-split policy; instr = instructions per control step,"
  echo " mean and max over $steps recorded steps under -icount; largest symbols in ${dir#"$ROOT"/}/*.symbols.txt)"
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
[ ${#jobs[@]} -gt 0 ] || jobs=(check fly)
for job in "${jobs[@]}"; do
  case $job in check | fly | sizes | figures) ;; *) die "unknown job '$job' (check, fly, sizes, figures)" ;; esac
done

step "compilers"
needs_old=0 needs_new=0
for job in "${jobs[@]}"; do
  case $job in check | figures) needs_old=1 ;; fly | sizes) needs_new=1 ;; esac
done
if [ $needs_new = 1 ]; then
  setup_new_rust
  echo "firmware: $("$NEW_RUST/rustc" --version) and its cargo, -Zbuild-std=core"
  step "the firmware workspace (firmware-example/cortex-m): format"
  (cd "$FW" && cargo fmt -- --check)
  if [[ " ${jobs[*]} " == *" fly "* ]]; then
    echo "building the flown firmware in the background (log: ${OUT#"$ROOT"/}/fly-build.log)"
    mkdir -p "$OUT"
    build_flown > "$OUT/fly-build.log" 2>&1 &
    FLY_BUILD_PID=$!
  fi
fi
if [ $needs_old = 1 ]; then
  for core in "${CORES[@]}"; do setup_rustc "$core"; build_rt "$core"; done
  build_host
fi
if [ $needs_new = 1 ]; then
  step "the host's dtpo-train and planar-arm (the rig)"
  cargo build -q -p dtpo-train -p planar-arm-example
fi
for job in "${jobs[@]}"; do "do_$job"; done
