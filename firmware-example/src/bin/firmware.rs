//! Freestanding x86-64 Linux binary: no std, no libc, own `_start`, raw syscalls.
//!
//! Pendulum's controller loop: sensor frames (θ, θ̇) in on stdin, actuator frames (the torque)
//! out on stdout. The start-up code and the syscalls are `firmware_example::freestanding`'s.
#![no_std]
#![no_main]

firmware_example::freestanding_main!(firmware_example::pendulum_controller);
