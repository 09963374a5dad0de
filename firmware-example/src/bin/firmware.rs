//! Freestanding x86-64 Linux binary: no std, no libc, own `_start`, raw syscalls.
//!
//! Pendulum's controller loop: sensor frames (θ, θ̇) in on stdin, actuator frames (the torque)
//! out on stdout. The start-up code and the syscalls are `dtpo_firmware::freestanding`'s.
#![no_std]
#![no_main]

dtpo_firmware::freestanding_main!(firmware_example::pendulum_controller);
