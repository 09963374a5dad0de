//! The example firmware on QEMU's `microbit` (an nRF51822, a Cortex-M0, `thumbv6m-none-eabi`):
//! the controller of this build (Pendulum's; feature `cartpole`: CartPole's) on the UART, through
//! nrf51-hal. Start-up is cortex-m-rt's; a panic halts (panic-halt).
#![no_std]
#![no_main]

use panic_halt as _;

#[cortex_m_rt::entry]
fn main() -> ! {
    firmware_example_cortex_m::run(firmware_example_cortex_m::microbit::MicrobitUart::take)
}
