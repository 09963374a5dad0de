//! The freestanding x86-64 Linux runtime (feature `freestanding`): no std, no libc, own
//! `_start`, raw syscalls. [`freestanding_main!`](crate::freestanding_main) turns a function
//! that makes a [`Controller`] into a whole binary: sensor frames in on stdin, actuator frames
//! out on stdout, the way a device talks over a UART to a hardware-in-the-loop rig; it exits 0
//! at end of input.
//!
//! The syscalls below and the start-up code in the macro are this platform's only code, and
//! the only `unsafe` of this crate (each block says why it is sound); on a Cortex-M they are
//! `cortex-m-rt`'s start-up and a UART driver (`firmware-example/cortex-m/`), and the
//! controller is unchanged. The macro's text lives here, so a binary using it
//! (firmware-example's `src/bin/firmware.rs`, the planar arm's) holds no `unsafe` of its own.
#![allow(unsafe_code)] // only the syscall shim below

use crate::Controller;

/// The three syscalls the loop needs.
pub mod sys {
    /// Reads up to `buf.len()` bytes from `fd`; returns the kernel's result.
    pub fn read(fd: i32, buf: &mut [u8]) -> isize {
        let ret: isize;
        // SAFETY: read(2) writes at most `buf.len()` bytes into a valid, exclusively borrowed slice.
        unsafe {
            core::arch::asm!("syscall", inlateout("rax") 0isize => ret, in("rdi") fd as isize,
                in("rsi") buf.as_mut_ptr(), in("rdx") buf.len(), lateout("rcx") _, lateout("r11") _,
                options(nostack));
        }
        ret
    }

    /// Writes `buf` to file descriptor `fd`; returns the kernel's result.
    pub fn write(fd: i32, buf: &[u8]) -> isize {
        let ret: isize;
        // SAFETY: write(2) reads `buf.len()` bytes from a valid slice; no memory is written.
        unsafe {
            core::arch::asm!("syscall", inlateout("rax") 1isize => ret, in("rdi") fd as isize,
                in("rsi") buf.as_ptr(), in("rdx") buf.len(), lateout("rcx") _, lateout("r11") _,
                options(nostack, readonly));
        }
        ret
    }

    /// Ends the process.
    pub fn exit(code: i32) -> ! {
        // SAFETY: exit(2) never returns and touches no memory of ours.
        unsafe {
            core::arch::asm!("syscall", in("rax") 60isize, in("rdi") code as isize, options(noreturn, nostack));
        }
    }
}

/// Writes all of `bytes` to stdout, retrying short writes; gives up on an error.
fn write_all(mut bytes: &[u8]) {
    while !bytes.is_empty() {
        let n = sys::write(1, bytes);
        if n <= 0 {
            return;
        }
        bytes = bytes.get(n as usize..).unwrap_or(&[]);
    }
}

/// The control loop: feeds stdin to `controller` and its answers to stdout until end of input
/// (exit 0) or a read error (exit 3).
pub fn run<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize>(
    mut controller: Controller<O, A, N, OBS, M, BUF>,
) -> !
where
    O: Fn(&[f64; N]) -> [f32; OBS],
    A: Fn(&[f32; OBS]) -> [f32; M],
{
    let mut buf = [0u8; 256];
    loop {
        let n = sys::read(0, &mut buf);
        if n <= 0 {
            // End of input (0) or an error (< 0): stop cleanly.
            sys::exit(if n == 0 { 0 } else { 3 });
        }
        let received = buf.get(..n as usize).unwrap_or(&[]);
        controller.feed(received, &mut |frame| write_all(frame));
    }
}

/// Defines a freestanding binary's entry point, C memory routines and panic handler, running
/// the controller that `$make()` returns with [`run`]. Use it at the top level of a
/// `#![no_std] #![no_main]` binary built with profile `firmware` and linked with
/// `-nostartfiles -nostdlib -static` (`dtpo_firmware::build::link_firmware` in the crate's `build.rs`):
///
/// ```ignore
/// #![no_std]
/// #![no_main]
/// dtpo_firmware::freestanding_main!(firmware_example::pendulum_controller);
/// ```
#[macro_export]
macro_rules! freestanding_main {
    ($make:expr) => {
        /// The C memory routines LLVM may call. The host target's compiler-builtins leaves them
        /// to libc, which this binary does not link. Volatile accesses stop LLVM from turning the
        /// loops back into calls to themselves.
        #[allow(unsafe_code)]
        mod freestanding_mem {
            /// # Safety
            /// `dst` must be valid for `n` byte writes.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn memset(dst: *mut u8, c: i32, n: usize) -> *mut u8 {
                for i in 0..n {
                    // SAFETY: the caller guarantees `dst..dst+n` is writable.
                    unsafe { dst.add(i).write_volatile(c as u8) };
                }
                dst
            }

            /// # Safety
            /// `src` valid for `n` reads, `dst` for `n` writes, not overlapping.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn memcpy(dst: *mut u8, src: *const u8, n: usize) -> *mut u8 {
                for i in 0..n {
                    // SAFETY: the caller guarantees both ranges are valid.
                    unsafe { dst.add(i).write_volatile(src.add(i).read_volatile()) };
                }
                dst
            }

            /// # Safety
            /// `src` valid for `n` reads, `dst` for `n` writes; they may overlap.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn memmove(dst: *mut u8, src: *const u8, n: usize) -> *mut u8 {
                if (dst as usize) <= (src as usize) {
                    for i in 0..n {
                        // SAFETY: forward copy is correct when dst is below src; ranges are valid.
                        unsafe { dst.add(i).write_volatile(src.add(i).read_volatile()) };
                    }
                } else {
                    for i in (0..n).rev() {
                        // SAFETY: backward copy is correct when dst is above src; ranges are valid.
                        unsafe { dst.add(i).write_volatile(src.add(i).read_volatile()) };
                    }
                }
                dst
            }

            /// # Safety
            /// `a` and `b` valid for `n` reads.
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn memcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
                for i in 0..n {
                    // SAFETY: the caller guarantees both ranges are readable.
                    let (x, y) = unsafe { (a.add(i).read_volatile(), b.add(i).read_volatile()) };
                    if x != y {
                        return i32::from(x) - i32::from(y);
                    }
                }
                0
            }

            /// # Safety
            /// As [`memcmp`].
            #[unsafe(no_mangle)]
            pub unsafe extern "C" fn bcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
                // SAFETY: same contract as memcmp.
                unsafe { memcmp(a, b, n) }
            }
        }

        #[panic_handler]
        fn panic(_: &::core::panic::PanicInfo) -> ! {
            $crate::freestanding::sys::exit(101)
        }

        // SAFETY: the kernel enters `_start` with a 16-byte aligned stack and no return address;
        // the trampoline clears the frame pointer, realigns and calls a normal function that
        // never returns.
        #[allow(unsafe_code)]
        #[unsafe(naked)]
        #[unsafe(no_mangle)]
        pub extern "C" fn _start() -> ! {
            ::core::arch::naked_asm!(
                "xor ebp, ebp",
                "and rsp, -16",
                "call {entry}",
                "ud2",
                entry = sym freestanding_entry
            )
        }

        extern "C" fn freestanding_entry() -> ! {
            $crate::freestanding::run(($make)())
        }
    };
}
