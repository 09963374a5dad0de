//! A counting global allocator: the bytes live on this thread, and their peak since a mark, so
//! that every fuzz input's allocation can be measured and held to its reader's bound.
//!
//! The only `unsafe` of this crate: a [`GlobalAlloc`] is an `unsafe` trait. The impl forwards
//! every call unchanged to [`System`] and only adds bookkeeping in thread-local cells.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The allocator; installed as `#[global_allocator]` in this crate's root, so the fuzz binary
/// and the tests are both measured.
#[derive(Debug)]
pub struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
    /// The reader and input running on this thread, named when one allocation is huge.
    static INPUT: Cell<(&'static str, u64)> = const { Cell::new(("", 0)) };
}

/// One allocation this large is named on stderr before it is attempted: if it fails, the
/// process aborts, and the line says which input to replay.
const HUGE: usize = 1 << 30;

/// Names the input now running on this thread (for the huge-allocation line).
pub fn set_input(reader: &'static str, index: u64) {
    let _ = INPUT.try_with(|i| i.set((reader, index)));
}

fn note_huge(size: usize) {
    use std::io::Write as _;
    let (reader, index) = INPUT.try_with(Cell::get).unwrap_or(("", 0));
    // Formatted on the stack: no allocation from inside the allocator.
    let mut line = std::io::Cursor::new([0u8; 256]);
    let _ = writeln!(
        line,
        "dtpo-fuzz: {reader}: input {index} allocates {size} bytes at once (replay it with --target {reader} --only {index} and the run's --seed)"
    );
    let n = usize::try_from(line.position()).unwrap_or(0);
    let _ = std::io::stderr().write_all(&line.get_ref()[..n]);
}

fn grow(n: usize) {
    // `try_with`: during thread teardown the cells may be gone; the count is then skipped.
    let _ = LIVE.try_with(|live| {
        let v = live.get().wrapping_add(n as isize);
        live.set(v);
        let _ = PEAK.try_with(|peak| {
            if v > peak.get() {
                peak.set(v);
            }
        });
    });
}

fn shrink(n: usize) {
    let _ = LIVE.try_with(|live| live.set(live.get().wrapping_sub(n as isize)));
}

// SAFETY: every method forwards its arguments unchanged to `System`, which upholds the
// `GlobalAlloc` contract; the bookkeeping touches only const-initialised thread-local `Cell`s,
// which neither allocate nor unwind.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() >= HUGE {
            note_huge(layout.size());
        }
        // SAFETY: the caller's contract for `alloc` is `System.alloc`'s.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() >= HUGE {
            note_huge(layout.size());
        }
        // SAFETY: as `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            grow(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` (through this allocator) with `layout`.
        unsafe { System.dealloc(ptr, layout) };
        shrink(layout.size());
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size >= HUGE {
            note_huge(new_size);
        }
        // SAFETY: as `dealloc`, and `new_size` is the caller's valid size.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            // Old and new block may both exist for a moment: count the new one first.
            grow(new_size);
            shrink(layout.size());
        }
        p
    }
}

/// Runs `f` and returns its result and the most bytes it had allocated at once on this thread
/// (above what was live when it started; what the result still holds counts).
pub fn peak_of<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let r = f();
    let peak = PEAK.with(Cell::get);
    (r, usize::try_from(peak.saturating_sub(base)).unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_the_peak_not_the_total() {
        let ((), peak) = peak_of(|| {
            for _ in 0..10 {
                drop(std::hint::black_box(vec![0u8; 1000]));
            }
        });
        assert!((1000..2000).contains(&peak), "{peak}");
        let (v, peak) = peak_of(|| vec![0u64; 100]);
        assert_eq!((v.len(), peak), (100, 800));
        let ((), peak) = peak_of(|| ());
        assert_eq!(peak, 0);
    }
}
