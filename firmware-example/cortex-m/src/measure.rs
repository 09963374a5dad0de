//! The measuring build (feature `measure`): instead of serving the UART, the controller is fed a
//! recorded closed-loop flight (`DTPO_FRAMES`, the bytes `dtpo-train fly --record` sent, in
//! flash) one byte at a time as [`dtpo_firmware::serve`] feeds it, and SysTick counts each
//! control step (from the byte after one frame's delimiter to its own, the answer encoded).
//! Under QEMU's `-icount shift=S,sleep=off` every instruction advances the clock by 2^S ns, so
//! ticks count instructions (`scripts/cortex-m.sh sizes` converts them with the board's
//! SysTick clock). Then the stack's high-water mark: cortex-m-rt painted the stack at reset
//! (feature `paint-stack`), and the lowest word no longer painted is as deep as it ever went.
//! The figures go out through semihosting, then QEMU exits.
#![allow(unsafe_code)] // the stack scan, with its SAFETY

use core::hint::black_box;
use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_semihosting::{debug, hprintln};
use dtpo_firmware::Controller;

static FRAMES: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/frames.bin"));

/// SysTick is a 24-bit down-counter.
const SYST_MASK: u32 = 0x00FF_FFFF;

/// Replays the recorded frames, prints the figures, exits QEMU.
pub fn run<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize>(
    mut controller: Controller<O, A, N, OBS, M, BUF>,
    mut syst: SYST,
) -> !
where
    O: Fn(&[f64; N]) -> [f32; OBS],
    A: Fn(&[f32; OBS]) -> [f32; M],
{
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(SYST_MASK);
    syst.clear_current();
    syst.enable_counter();
    let (mut steps, mut ticks, mut max, mut answered) = (0u32, 0u64, 0u32, 0u32);
    // The answers are only counted, through black_box, so that computing them cannot be
    // optimized away.
    let mut send = |frame: &[u8]| answered = answered.wrapping_add(black_box(frame).len() as u32);
    let mut start = SYST::get_current();
    for byte in FRAMES {
        controller.feed(&[black_box(*byte)], &mut send);
        if *byte == 0 {
            let spent = start.wrapping_sub(SYST::get_current()) & SYST_MASK;
            steps += 1;
            ticks += u64::from(spent);
            max = max.max(spent);
            start = SYST::get_current();
        }
    }
    let (used, region) = stack_high_water();
    hprintln!(
        "dtpo-measure steps={} ticks={} max_ticks={} stack_used={} stack_region={} answer_bytes={} errors={}",
        steps,
        ticks,
        max,
        used,
        region,
        answered,
        controller.errors()
    );
    debug::exit(debug::EXIT_SUCCESS);
    #[allow(clippy::empty_loop)] // QEMU has exited
    loop {}
}

/// (bytes of stack ever used, bytes of the stack region), from cortex-m-rt's paint.
fn stack_high_water() -> (usize, usize) {
    unsafe extern "C" {
        static _stack_end: u32;
        static _stack_start: u32;
    }
    let low = &raw const _stack_end as usize;
    let high = &raw const _stack_start as usize;
    let mut p = low;
    // SAFETY: `_stack_end..._stack_start` is the stack region of cortex-m-rt's link.x, RAM that
    // is always mapped and word-aligned; words below the live stack are only read.
    while p < high && unsafe { (p as *const u32).read_volatile() } == cortex_m_rt::STACK_PAINT_VALUE {
        p += 4;
    }
    (high - p, high - low)
}
