//! The CMSDK APB UART of Arm's MPS2 boards (UART0 at 0x4000_4000, QEMU's first `-serial`).
//! No maintained crate drives it (the MPS2 is an FPGA prototyping board; its peripherals have no
//! PAC or HAL on crates.io), so this is the few registers the firmware needs.
//!
//! A read sleeps (`wfi`) until a byte is there instead of spinning: the UART's receive interrupt
//! (IRQ 0 on the AN385/AN386) is enabled in the NVIC but masked by PRIMASK, so it only wakes the
//! core and no handler runs. Under QEMU that lets the emulator idle between frames rather than
//! burn a host core polling, which is most of a closed loop's time.
#![allow(unsafe_code)] // the register accesses below, each with its SAFETY

use core::sync::atomic::{AtomicBool, Ordering};

const BASE: usize = 0x4000_4000;
const DATA: *mut u32 = BASE as *mut u32;
const STATE: *mut u32 = (BASE + 0x04) as *mut u32;
const CTRL: *mut u32 = (BASE + 0x08) as *mut u32;
const INTCLEAR: *mut u32 = (BASE + 0x0C) as *mut u32;
const BAUDDIV: *mut u32 = (BASE + 0x10) as *mut u32;
const TX_FULL: u32 = 1;
const RX_FULL: u32 = 2;
/// CTRL: transmitter, receiver, receive interrupt.
const CTRL_TX_RX_RXINT: u32 = 0b1011;
const RX_INT: u32 = 2;
/// The NVIC's set-enable and clear-pending registers of IRQs 0–31; the UART's receive IRQ is 0.
const NVIC_ISER0: *mut u32 = 0xE000_E100 as *mut u32;
const NVIC_ICPR0: *mut u32 = 0xE000_E280 as *mut u32;
const UART0_RX_IRQ: u32 = 1 << 0;

static TAKEN: AtomicBool = AtomicBool::new(false);

/// UART0, owned: at most one exists, so nothing else touches its registers.
#[derive(Debug)]
pub struct Uart0(());

impl dtpo_firmware::ByteLink for Uart0 {
    fn read_byte(&mut self) -> u8 {
        Uart0::read_byte(self)
    }

    fn write(&mut self, bytes: &[u8]) {
        Uart0::write(self, bytes);
    }
}

impl Uart0 {
    /// The UART, transmitter and receiver enabled; `None` when it was taken already.
    pub fn take() -> Option<Self> {
        if TAKEN.swap(true, Ordering::AcqRel) {
            return None;
        }
        // Interrupts stay masked: the receive interrupt only ends a `wfi`.
        cortex_m::interrupt::disable();
        // SAFETY: UART0's registers on the MPS2 boards (AN386 included), and the NVIC's enable
        // bit of its receive IRQ; we hold the only `Uart0`, so no other code accesses them, and
        // with PRIMASK set the enabled IRQ never enters a handler.
        unsafe {
            // QEMU refuses to transmit with a divider below 16; 25 MHz / 217 ≈ 115 200 baud.
            BAUDDIV.write_volatile(217);
            CTRL.write_volatile(CTRL_TX_RX_RXINT);
            NVIC_ISER0.write_volatile(UART0_RX_IRQ);
        }
        Some(Uart0(()))
    }

    /// Waits (asleep) for and returns one received byte.
    pub fn read_byte(&mut self) -> u8 {
        loop {
            // SAFETY: the state and data registers of the UART we own, the UART's interrupt
            // clear register and the NVIC's pending bit of its IRQ (no one else uses either).
            // The state is checked before every sleep, so a byte that arrived after a clear is
            // never slept through.
            unsafe {
                if STATE.read_volatile() & RX_FULL != 0 {
                    let byte = DATA.read_volatile() as u8;
                    INTCLEAR.write_volatile(RX_INT);
                    NVIC_ICPR0.write_volatile(UART0_RX_IRQ);
                    return byte;
                }
            }
            cortex_m::asm::wfi();
        }
    }

    /// Sends `bytes`, waiting while the transmitter is full.
    pub fn write(&mut self, bytes: &[u8]) {
        for byte in bytes {
            // SAFETY: polling the state register and writing the data register of the UART we
            // own.
            unsafe {
                while STATE.read_volatile() & TX_FULL != 0 {}
                DATA.write_volatile(u32::from(*byte));
            }
        }
    }
}
