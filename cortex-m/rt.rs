//! Start-up, semihosting and SysTick for the policy check's harness (`check.rs`). Not a
//! workspace member: `scripts/cortex-m.sh` builds it with Debian's rustc 1.63 without cargo (the
//! check also proves the generated code builds with that compiler), so cortex-m-rt and the
//! cortex-m crate, which the firmware (`firmware-example/cortex-m/`) runs on, are out of reach
//! here: this file is what remains hand-written, for the old compiler only.
//!
//! Everything here is the minimum QEMU needs: a vector table, a reset handler that copies
//! `.data`, zeroes `.bss` and (with `--cfg cm_fpu`) enables the FPU before any Rust code runs,
//! and ARM semihosting (`bkpt 0xab`) for files, the console and the exit code.
#![no_std]
#![deny(unsafe_op_in_unsafe_fn)]

use core::arch::{asm, global_asm};

// The vector table: initial stack pointer, reset, then every other exception (NMI, HardFault,
// the configurable faults, SVCall, PendSV, SysTick) to `cm_fault`, so that a crash ends QEMU
// with a failure instead of executing whatever follows the table. The linker sets the Thumb bit
// of each handler's address.
global_asm!(
    ".section .vector_table, \"a\"",
    ".global __cm_vectors",
    "__cm_vectors:",
    ".word _stack_top",
    ".word cm_reset",
    ".rept 14",
    ".word cm_fault",
    ".endr",
);

// Reset: copy `.data` from flash, zero `.bss`, then `cm_main`. Written in assembly because no
// Rust code may run before the FPU is on (the compiler may use FPU registers anywhere), and in
// Thumb-1 instructions only, so that the same code runs on the Cortex-M0.
global_asm!(
    ".section .text.cm_reset, \"ax\"",
    ".global cm_reset",
    ".type cm_reset, %function",
    ".thumb_func",
    "cm_reset:",
    "    bl cm_fpu_on",
    "    ldr r0, =_sdata",
    "    ldr r1, =_edata",
    "    ldr r2, =_sidata",
    "1:  cmp r0, r1",
    "    bhs 2f",
    "    ldr r3, [r2]",
    "    str r3, [r0]",
    "    adds r0, #4",
    "    adds r2, #4",
    "    b 1b",
    "2:  ldr r0, =_sbss",
    "    ldr r1, =_ebss",
    "    movs r2, #0",
    "3:  cmp r0, r1",
    "    bhs 4f",
    "    str r2, [r0]",
    "    adds r0, #4",
    "    b 3b",
    "4:  bl cm_main",
    "    b 4b",
    ".ltorg",
    ".size cm_reset, . - cm_reset",
);

// Cortex-M4F: full access to CP10 and CP11 (the FPU) in CPACR, then barriers so that the next
// instruction sees it. A Cortex-M0 has no CPACR (the store would fault), so there it is a no-op.
#[cfg(cm_fpu)]
global_asm!(
    ".section .text.cm_fpu_on, \"ax\"",
    ".global cm_fpu_on",
    ".type cm_fpu_on, %function",
    ".thumb_func",
    "cm_fpu_on:",
    "    ldr r0, =0xE000ED88",
    "    ldr r1, [r0]",
    "    orr r1, r1, #0x00F00000",
    "    str r1, [r0]",
    "    dsb",
    "    isb",
    "    bx lr",
    ".ltorg",
);

#[cfg(not(cm_fpu))]
global_asm!(
    ".section .text.cm_fpu_on, \"ax\"",
    ".global cm_fpu_on",
    ".type cm_fpu_on, %function",
    ".thumb_func",
    "cm_fpu_on:",
    "    bx lr",
);

/// Any exception but reset: report and fail.
#[no_mangle]
pub extern "C" fn cm_fault() -> ! {
    fail("cortex-m harness: fault (HardFault or another exception)")
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    fail("cortex-m harness: panic")
}

/// One semihosting call: operation `op`, parameter `arg` (a value or the address of a block).
///
/// # Safety
/// `arg` must be what `op` expects: for the calls below, the address of a parameter block whose
/// pointers are valid for what the call does with them (read a name or bytes, write at most the
/// given length into a buffer nobody else uses meanwhile).
unsafe fn semihost(op: u32, arg: usize) -> isize {
    let result: isize;
    // SAFETY: `bkpt 0xab` is the ARM semihosting trap; QEMU (started with
    // `-semihosting-config enable=on`) performs `op` and returns in r0; the caller vouches for
    // `arg`.
    unsafe {
        asm!("bkpt #0xab", inout("r0") op as isize => result, in("r1") arg, options(nostack));
    }
    result
}

const SYS_OPEN: u32 = 0x01;
const SYS_CLOSE: u32 = 0x02;
const SYS_WRITE: u32 = 0x05;
const SYS_READ: u32 = 0x06;
const SYS_EXIT: u32 = 0x18;
/// `ADP_Stopped_ApplicationExit`: QEMU exits with status 0.
const EXIT_OK: usize = 0x20026;
/// `ADP_Stopped_RunTimeErrorUnknown`: QEMU exits with status 1.
const EXIT_FAIL: usize = 0x20023;

/// An open host file (semihosting handle).
#[derive(Clone, Copy)]
pub struct File(isize);

/// How to open a host file: semihosting's `fopen` modes "rb" and "wb".
#[derive(Clone, Copy)]
pub enum Mode {
    /// Read, binary.
    Read = 1,
    /// Write (truncate or create), binary.
    Write = 5,
}

impl File {
    /// Opens the host file `name` (relative to QEMU's working directory); `None` if it cannot.
    pub fn open(name: &str, mode: Mode) -> Option<File> {
        // Semihosting wants a NUL-terminated name.
        let mut path = [0u8; 64];
        if name.len() >= path.len() {
            fail("cortex-m harness: file name too long");
        }
        path[..name.len()].copy_from_slice(name.as_bytes());
        let block = [path.as_ptr() as usize, mode as usize, name.len()];
        // SAFETY: SYS_OPEN reads the NUL-terminated name in `path`, which outlives the call.
        let h = unsafe { semihost(SYS_OPEN, block.as_ptr() as usize) };
        if h < 0 {
            None
        } else {
            Some(File(h))
        }
    }

    /// The console (QEMU's stdout, or the chardev given to `-semihosting-config`).
    pub fn console() -> File {
        match File::open(":tt", Mode::Write) {
            Some(f) => f,
            None => exit(false),
        }
    }

    /// Reads until `buf` is full or the file ends; returns the bytes read.
    pub fn read(self, buf: &mut [u8]) -> usize {
        let block = [self.0 as usize, buf.as_mut_ptr() as usize, buf.len()];
        // SAFETY: SYS_READ writes at most `buf.len()` bytes into `buf`, borrowed mutably here.
        // The result is the number of bytes *not* read.
        let left = unsafe { semihost(SYS_READ, block.as_ptr() as usize) };
        if left < 0 || left as usize > buf.len() {
            fail("cortex-m harness: SYS_READ failed");
        }
        buf.len() - left as usize
    }

    /// Writes all of `bytes`.
    pub fn write(self, bytes: &[u8]) {
        let block = [self.0 as usize, bytes.as_ptr() as usize, bytes.len()];
        // SAFETY: SYS_WRITE reads `bytes.len()` bytes from `bytes`.
        if unsafe { semihost(SYS_WRITE, block.as_ptr() as usize) } != 0 {
            fail("cortex-m harness: SYS_WRITE failed");
        }
    }

    /// Closes the file.
    pub fn close(self) {
        let block = [self.0 as usize];
        // SAFETY: SYS_CLOSE reads the handle from `block`.
        unsafe { semihost(SYS_CLOSE, block.as_ptr() as usize) };
    }
}

/// Ends the emulation: QEMU exits with status 0 (`ok`) or 1.
pub fn exit(ok: bool) -> ! {
    loop {
        // SAFETY: on 32-bit ARM, SYS_EXIT takes the reason code itself, no memory.
        unsafe { semihost(SYS_EXIT, if ok { EXIT_OK } else { EXIT_FAIL }) };
    }
}

/// Prints `message` and a newline on the console and fails.
pub fn fail(message: &str) -> ! {
    let console = File::console();
    console.write(message.as_bytes());
    console.write(b"\n");
    exit(false)
}

/// SysTick's registers (the same on every Cortex-M).
const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;

/// Starts SysTick as a free-running 24-bit down-counter on the processor clock. Under QEMU's
/// `-icount` the clock advances by a fixed time per instruction, so tick differences count
/// instructions deterministically.
pub fn systick_start() {
    // SAFETY: SysTick's registers exist at these addresses on every Cortex-M; nothing else in
    // the harness uses SysTick.
    unsafe {
        SYST_RVR.write_volatile(0x00FF_FFFF);
        SYST_CVR.write_volatile(0);
        // CLKSOURCE = processor clock, ENABLE; no interrupt.
        SYST_CSR.write_volatile(0b101);
    }
}

/// SysTick's current value (it counts down).
#[inline(always)]
pub fn systick() -> u32 {
    // SAFETY: a read of SysTick's current-value register has no side effect.
    unsafe { SYST_CVR.read_volatile() }
}
