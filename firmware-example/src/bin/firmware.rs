//! Freestanding x86-64 Linux binary: no std, no libc, own `_start`, raw syscalls.
//!
//! It flies the seed policy on dtpo-core's Pendulum from a fixed start state and prints the return,
//! proving that dtpo-core links into a binary with neither `std` nor an allocator.
#![no_std]
#![no_main]
#![allow(unsafe_code)] // only the start-up and syscall shim below

use dtpo_core::env::{Env, Pendulum, PendulumState};

mod sys {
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

/// The C memory routines LLVM may call. The host target's compiler-builtins leaves them to libc,
/// which this binary does not link. Volatile accesses stop LLVM from turning the loops back into
/// calls to themselves.
mod mem {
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
fn panic(_: &core::panic::PanicInfo) -> ! {
    sys::exit(101)
}

// SAFETY: the kernel enters `_start` with a 16-byte aligned stack and no return address; the
// trampoline clears the frame pointer, realigns and calls a normal function that never returns.
#[unsafe(naked)]
#[unsafe(no_mangle)]
pub extern "C" fn _start() -> ! {
    core::arch::naked_asm!("xor ebp, ebp", "and rsp, -16", "call {entry}", "ud2", entry = sym entry)
}

/// Formats a non-negative integer into `buf`, returning the used tail.
fn decimal(mut v: u64, buf: &mut [u8; 20]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 || i == 0 {
            break;
        }
    }
    &buf[i..]
}

extern "C" fn entry() -> ! {
    let Some(policy) = firmware_example::seed_policy() else {
        sys::exit(2)
    };
    let mut env = Pendulum::default();
    let mut obs = env.reset_to(PendulumState {
        theta: core::f64::consts::PI,
        theta_dot: 0.0,
    });
    let mut ret = 0.0f64;
    loop {
        let torque = match policy.mean(&obs) {
            Ok([t]) => *t,
            _ => 0.0,
        };
        let step = env.step(&[torque]);
        ret += step.reward;
        obs = step.obs;
        if step.done() {
            break;
        }
    }
    let mut buf = [0u8; 20];
    sys::write(1, b"seed policy return: -");
    sys::write(1, decimal((-ret * 1000.0) as u64, &mut buf));
    sys::write(1, b" (x1e-3)\n");
    sys::exit(0)
}
