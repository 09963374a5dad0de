//! The closed-loop harness: the policy behind the emulated UART (QEMU's first serial port on the
//! MPS2 board), answering one request per control step.
//!
//! Frames (fixed size, little-endian; the host side is `tests/examples/cortex_m/fly.rs`):
//!
//! ```text
//! request  'a' seq obs[0..OBS_DIM] as f32 bits      answer 'a' seq act(obs) as f32 bits
//! request  'f' seq obs[0..OBS_DIM] as i32           answer 'f' seq act_fixed(obs) as i32
//! request  'q'                                      the emulation ends (QEMU exits 0)
//! ```
//!
//! Anything else ends it with a failure, so that a stream out of step cannot go unnoticed.
#![no_std]
#![no_main]

extern crate cm_rt as rt;

use rt::uart;

#[allow(dead_code)] // a case need not have every function
mod case {
    include!(env!("DTPO_CM_CASE"));
}

use case::{ACT_DIM, OBS_DIM};

fn read_word() -> u32 {
    u32::from_le_bytes([uart::read_byte(), uart::read_byte(), uart::read_byte(), uart::read_byte()])
}

fn answer(tag: u8, seq: u8, words: &[u32; ACT_DIM]) {
    uart::write_byte(tag);
    uart::write_byte(seq);
    for w in words {
        for b in w.to_le_bytes() {
            uart::write_byte(b);
        }
    }
}

#[no_mangle]
pub extern "C" fn cm_main() -> ! {
    uart::init();
    loop {
        let tag = uart::read_byte();
        match tag {
            b'a' => {
                let seq = uart::read_byte();
                let mut obs = [0.0f32; OBS_DIM];
                for x in obs.iter_mut() {
                    *x = f32::from_bits(read_word());
                }
                let act = case::ACT.unwrap_or_else(|| rt::fail("uart harness: the policy has no act"));
                answer(tag, seq, &act(&obs).map(f32::to_bits));
            }
            b'f' => {
                let seq = uart::read_byte();
                let mut obs = [0i32; OBS_DIM];
                for q in obs.iter_mut() {
                    *q = read_word() as i32;
                }
                let act = case::ACT_FIXED.unwrap_or_else(|| rt::fail("uart harness: the policy has no act_fixed"));
                answer(tag, seq, &act(&obs).map(|q| q as u32));
            }
            b'q' => rt::exit(true),
            _ => rt::fail("uart harness: unknown request tag"),
        }
    }
}
