//! An empty stand-in for the `compiler_builtins` crate, which rustc insists on linking into every
//! staticlib. The soft-float, division and memory routines it would provide come from
//! `arm-none-eabi-gcc`'s libgcc and newlib's libc at link time instead. Only for a rustc without
//! the target's own standard library (Debian's); a rustup target brings the real crate.
#![feature(no_core, compiler_builtins)]
#![compiler_builtins]
#![no_core]
