//! What the Cortex-M binaries of the example firmware share: the controller the build flies
//! ([`controller`], chosen by feature), the UART of each emulated board ([`cmsdk`] on the MPS2,
//! nrf51-hal's on the microbit), and the measuring build's replay ([`measure`], feature
//! `measure`). The controller and its frame loop are dtpo-firmware's, unchanged from the x86-64
//! firmware; start-up is cortex-m-rt's.
#![no_std]

#[cfg(board = "mps2-an386")]
pub mod cmsdk;
#[cfg(feature = "measure")]
pub mod measure;
#[cfg(board = "microbit")]
pub mod microbit;

/// The firmware's `main`, the same on every board: `link()` makes the board's UART, on which
/// [`dtpo_firmware::serve`] runs [`controller`]; the measuring build (feature `measure`) replays
/// its recorded frames instead and exits.
pub fn run<L: dtpo_firmware::ByteLink>(link: impl FnOnce() -> Option<L>) -> ! {
    #[cfg(feature = "measure")]
    {
        let _ = link;
        let core = cortex_m::Peripherals::take().expect("taken once, here");
        measure::run(controller(), core.SYST)
    }
    #[cfg(not(feature = "measure"))]
    {
        let mut uart = link().expect("taken once, here");
        dtpo_firmware::serve(controller(), &mut uart)
    }
}

#[cfg(all(feature = "arm", feature = "cartpole"))]
compile_error!("features `arm` and `cartpole` pick different controllers: choose one");

/// The controller this build flies: Pendulum's (firmware-example, with `act`, or `act_fixed`
/// under feature `fixed-policy`).
#[cfg(not(any(feature = "arm", feature = "cartpole")))]
pub use firmware_example::pendulum_controller as controller;

/// The controller this build flies: the planar arm's (feature `arm`).
#[cfg(feature = "arm")]
pub use planar_arm_example::controller;

/// The controller this build flies: CartPole's (feature `cartpole`), an action index out.
#[cfg(feature = "cartpole")]
pub use firmware_example::cartpole::controller;
