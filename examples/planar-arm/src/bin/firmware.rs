//! The arm's freestanding x86-64 Linux firmware: sensor frames of 6 measurements in on stdin,
//! actuator frames of 2 torques out on stdout, no std, no libc. Build it with
//! `cargo build -p planar-arm-example --no-default-features --features freestanding --profile firmware`.
#![no_std]
#![no_main]

dtpo_firmware::freestanding_main!(planar_arm_example::controller);
