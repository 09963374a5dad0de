//! The equivalence and measurement harness: runs a compiled policy on every input the host
//! prepared and writes back what it returned, and how many SysTick ticks each call took.
//!
//! The case (`case.rs`, named by `DTPO_CM_CASE` at compile time, written by the host tool
//! `cargo run -p dtpo-tests --example cortex_m`) says which functions exist:
//!
//! ```text
//! pub const OBS_DIM: usize;  pub const ACT_DIM: usize;
//! pub type FIn; pub type FOut; pub type QIn; pub type QOut;      // 32-bit words: f32, i32, i16
//! pub const ACT: Option<fn(&[FIn; OBS_DIM]) -> [FOut; ACT_DIM]>;
//! pub const ACT_INDEX: Option<fn(&[FIn; OBS_DIM]) -> usize>;
//! pub const ACT_FIXED: Option<fn(&[QIn; OBS_DIM]) -> [QOut; ACT_DIM]>;
//! pub const ACT_INDEX_FIXED: Option<fn(&[QIn; OBS_DIM]) -> usize>;
//! ```
//!
//! For each of `check_f32`, `probe_f32`, `bench_f32` (through `ACT`) and `check_fixed`,
//! `probe_fixed`, `bench_fixed` (through `ACT_FIXED`) whose `.in` file exists in QEMU's working
//! directory: rows of `OBS_DIM` little-endian 32-bit words in; rows of `ACT_DIM` words, plus the
//! index when the function has one, to `.out`; one SysTick count per call to `.ticks`.
//! `calib.ticks` holds the counts of an empty measurement and of 64 and 128 `nop`s, from which
//! the host converts ticks to instructions (under QEMU's `-icount` every instruction takes the
//! same virtual time).
#![no_std]
#![no_main]

extern crate cm_rt as rt;

use rt::{File, Mode};

#[allow(dead_code)] // a case need not have every function
mod case {
    include!(env!("DTPO_CM_CASE"));
}

use case::{ACT_DIM, OBS_DIM};

/// A value the host sends or receives as one 32-bit word.
trait Word: Copy + Default {
    fn from_word(w: u32) -> Self;
    fn to_word(self) -> u32;
}

impl Word for f32 {
    fn from_word(w: u32) -> Self {
        f32::from_bits(w)
    }
    fn to_word(self) -> u32 {
        self.to_bits()
    }
}

impl Word for i32 {
    fn from_word(w: u32) -> Self {
        w as i32
    }
    fn to_word(self) -> u32 {
        self as u32
    }
}

/// emlearn's int16 features (the host sends them sign-extended).
impl Word for i16 {
    fn from_word(w: u32) -> Self {
        w as i32 as i16
    }
    fn to_word(self) -> u32 {
        i32::from(self) as u32
    }
}

fn word(bytes: &[u8]) -> u32 {
    u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])
}

/// Rows per read: small enough for the Cortex-M0's 16 KiB of RAM.
const ROWS: usize = 16;
const IN_ROW: usize = 4 * OBS_DIM;
const OUT_ROW: usize = 4 * (ACT_DIM + 1);

/// Runs `f` (and `index`, if any) on every row of `{name}.in`, if that file exists.
fn run<I: Word, O: Word>(name: &str, f: fn(&[I; OBS_DIM]) -> [O; ACT_DIM], index: Option<fn(&[I; OBS_DIM]) -> usize>) {
    let mut path = [0u8; 32];
    let file = |suffix: &str, path: &mut [u8; 32]| -> usize {
        let n = name.len() + suffix.len();
        path[..name.len()].copy_from_slice(name.as_bytes());
        path[name.len()..n].copy_from_slice(suffix.as_bytes());
        n
    };
    let n = file(".in", &mut path);
    let input = match File::open(as_str(&path[..n]), Mode::Read) {
        Some(f) => f,
        None => return,
    };
    let n = file(".out", &mut path);
    let output = File::open(as_str(&path[..n]), Mode::Write).unwrap_or_else(|| rt::fail("cannot create .out"));
    let n = file(".ticks", &mut path);
    let ticks = File::open(as_str(&path[..n]), Mode::Write).unwrap_or_else(|| rt::fail("cannot create .ticks"));
    let mut inbuf = [0u8; ROWS * IN_ROW];
    let mut outbuf = [0u8; ROWS * OUT_ROW];
    let mut tickbuf = [0u8; ROWS * 4];
    let out_row = 4 * (ACT_DIM + usize::from(index.is_some()));
    loop {
        let got = input.read(&mut inbuf);
        if got % IN_ROW != 0 {
            rt::fail("a .in file ends inside a row");
        }
        let rows = got / IN_ROW;
        for r in 0..rows {
            let mut obs = [I::default(); OBS_DIM];
            for (i, x) in obs.iter_mut().enumerate() {
                *x = I::from_word(word(&inbuf[r * IN_ROW + 4 * i..]));
            }
            let t0 = rt::systick();
            let action = f(&obs);
            let t1 = rt::systick();
            // SysTick counts down, modulo 2^24.
            let dt = t0.wrapping_sub(t1) & 0x00FF_FFFF;
            tickbuf[4 * r..4 * r + 4].copy_from_slice(&dt.to_le_bytes());
            let out = &mut outbuf[r * out_row..(r + 1) * out_row];
            for (d, a) in action.iter().enumerate() {
                out[4 * d..4 * d + 4].copy_from_slice(&a.to_word().to_le_bytes());
            }
            if let Some(index) = index {
                out[4 * ACT_DIM..].copy_from_slice(&(index(&obs) as u32).to_le_bytes());
            }
        }
        output.write(&outbuf[..rows * out_row]);
        ticks.write(&tickbuf[..rows * 4]);
        if got < inbuf.len() {
            break;
        }
    }
    input.close();
    output.close();
    ticks.close();
}

fn as_str(bytes: &[u8]) -> &str {
    core::str::from_utf8(bytes).unwrap_or_else(|_| rt::fail("file name is not UTF-8"))
}

// 64 and 128 `nop`s as functions of their own, for the calibration below. (Not inline `asm!`:
// LLVM sizes an inline block by its statements, so a `.rept` there breaks its literal-pool
// placement on the Cortex-M0.)
core::arch::global_asm!(
    ".section .text.cm_nops, \"ax\"",
    ".global cm_nops64",
    ".type cm_nops64, %function",
    ".thumb_func",
    "cm_nops64:",
    ".rept 64",
    "nop",
    ".endr",
    "bx lr",
    ".global cm_nops128",
    ".type cm_nops128, %function",
    ".thumb_func",
    "cm_nops128:",
    ".rept 128",
    "nop",
    ".endr",
    "bx lr",
);

extern "C" {
    fn cm_nops64();
    fn cm_nops128();
}

/// The ticks of an empty measurement and of calls to 64 and 128 `nop`s: the host takes the
/// ticks per instruction from the difference of the last two (the call, the return and whatever
/// the compiler schedules around the reads cancel) and subtracts the first from every call.
fn calibrate() {
    let t0 = rt::systick();
    let t1 = rt::systick();
    let empty = t0.wrapping_sub(t1) & 0x00FF_FFFF;
    let t0 = rt::systick();
    // SAFETY: `nop`s and a return: no memory, no registers but the link register.
    unsafe { cm_nops64() };
    let t1 = rt::systick();
    let n64 = t0.wrapping_sub(t1) & 0x00FF_FFFF;
    let t0 = rt::systick();
    // SAFETY: as above.
    unsafe { cm_nops128() };
    let t1 = rt::systick();
    let n128 = t0.wrapping_sub(t1) & 0x00FF_FFFF;
    let file = File::open("calib.ticks", Mode::Write).unwrap_or_else(|| rt::fail("cannot create calib.ticks"));
    for t in [empty, n64, n128] {
        file.write(&t.to_le_bytes());
    }
    file.close();
}

#[no_mangle]
pub extern "C" fn cm_main() -> ! {
    rt::systick_start();
    calibrate();
    for (f32_name, fixed_name) in [
        ("check_f32", "check_fixed"),
        ("probe_f32", "probe_fixed"),
        ("bench_f32", "bench_fixed"),
    ] {
        if let Some(act) = case::ACT {
            run(f32_name, act, case::ACT_INDEX);
        }
        if let Some(act) = case::ACT_FIXED {
            run(fixed_name, act, case::ACT_INDEX_FIXED);
        }
    }
    rt::exit(true)
}
