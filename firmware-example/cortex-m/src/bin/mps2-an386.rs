//! The example firmware on QEMU's `mps2-an386` (a Cortex-M4F, `thumbv7em-none-eabihf`): the
//! controller of this build (Pendulum's; feature `arm`: the planar arm's) on UART0, frames in and
//! out exactly as over the x86-64 firmware's stdin and stdout. Start-up is cortex-m-rt's; a panic
//! halts (panic-halt), and the rig then reports a timeout.
#![no_std]
#![no_main]

use panic_halt as _;

#[cortex_m_rt::entry]
fn main() -> ! {
    firmware_example_cortex_m::run(firmware_example_cortex_m::cmsdk::Uart0::take)
}
