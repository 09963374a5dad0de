//! The microbit's UART (the nRF51822's UART0, QEMU's first `-serial`), driven by nrf51-hal: its
//! `Uart` as a [`ByteLink`](dtpo_firmware::ByteLink).
//!
//! The HAL's read polls, so QEMU spins a host core while the M0 waits for a frame.
//!
//! The HAL primes the transmitter with a dummy write to TXD before it enables the UART, so that
//! EVENTS_TXDRDY is set when its first `write` waits for it. QEMU 7.2's model
//! (`hw/char/nrf51_uart.c`) ignores every register write while the UART is disabled and a TXD
//! write before STARTTX, so there TXDRDY never rises and the first answer waited forever (the
//! firmware did receive: seen with `-trace 'nrf51_uart*'`). [`MicrobitUart::take`] therefore sets
//! the UART up twice: the second set-up's dummy write happens with the UART enabled and started,
//! goes out as one `0x00` byte (an empty COBS frame, which the rig skips) and sets TXDRDY, on
//! QEMU and on a real nRF51 alike.

use embedded_io::{Read, Write};
use nrf51_hal::gpio::{Level, p0};
use nrf51_hal::pac::{Peripherals, UART0};
use nrf51_hal::uart::{Baudrate, Parity, Pins, Uart};

/// UART0 at 115 200 baud on the microbit's USB-serial pins (TX P0.24, RX P0.25).
#[allow(missing_debug_implementations)] // the HAL's Uart has no Debug
pub struct MicrobitUart(Uart<UART0>);

impl MicrobitUart {
    /// Takes the peripherals (`None` when taken already) and sets the UART up.
    pub fn take() -> Option<Self> {
        let p = Peripherals::take()?;
        let pins = p0::Parts::new(p.GPIO);
        let pins = Pins {
            txd: pins.p0_24.into_push_pull_output(Level::High).degrade(),
            rxd: pins.p0_25.into_floating_input().degrade(),
            cts: None,
            rts: None,
        };
        let first = Uart::new(p.UART0, pins, Parity::EXCLUDED, Baudrate::BAUD115200);
        // Again, now that the UART is enabled and started: its priming write sets TXDRDY (see the
        // module's documentation).
        let (uart, pins) = first.free();
        let uart = Uart::new(uart, pins, Parity::EXCLUDED, Baudrate::BAUD115200);
        Some(MicrobitUart(uart))
    }
}

impl dtpo_firmware::ByteLink for MicrobitUart {
    fn read_byte(&mut self) -> u8 {
        let mut byte = [0u8];
        // The HAL's read waits for a byte and cannot fail (its error type is Infallible).
        let Ok(_) = self.0.read(&mut byte);
        byte[0]
    }

    fn write(&mut self, bytes: &[u8]) {
        let Ok(()) = self.0.write_all(bytes);
    }
}
