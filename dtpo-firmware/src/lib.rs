//! The part of a dtpo firmware that is the same on every device: [`Controller`] (sensor frames
//! of `N` measurements in, the plant's own observation function
//! ([`Env::observe`](dtpo_core::env::Env::observe)) through [`plant_observation`], a generated
//! policy, actuator frames of `M` commands out, bad chunks answered with the safe action), the
//! byte-at-a-time loop a UART firmware runs ([`serve`]), and, for a firmware crate's `build.rs`,
//! the linker setup of its binaries (feature `build`: [`build`]).
//!
//! Why a crate of its own, not modules of dtpo-core: dtpo-core is the numerics every side shares
//! (the trainer links it with `std`), and it stays free of anything that only a device runs; and
//! why not firmware-example: that crate is an example (its binaries, its policy), and a user's
//! firmware, such as the planar arm's, must not depend on someone else's example. Everything here
//! is `no_std`, allocation-free and target-independent, so it builds unchanged for x86-64 and for
//! any Cortex-M (checked by `scripts/cortex-m.sh`).
//!
//! Feature `freestanding` adds the x86-64 Linux runtime ([`freestanding`], its
//! `freestanding_main!`): no std, no libc, own `_start`, raw syscalls; its `unsafe` is the only
//! `unsafe` of this crate, each block with its `// SAFETY:`. On a microcontroller
//! `cortex-m-rt` and a UART driver take its place (`firmware-example/cortex-m/`).
#![cfg_attr(not(feature = "build"), no_std)]

#[cfg(feature = "build")]
pub mod build;
#[cfg(feature = "freestanding")]
pub mod freestanding;

use dtpo_core::env::Env;
use dtpo_core::wire::{self, ActuatorFrame, Chunk, FrameReader, SensorFrame, Status};

/// The observation function of plant `E` on `N` measurements, checked at compile time against
/// the plant's [`Env::MEASUREMENTS`]: what a [`Controller`] for `E` is built from.
pub fn plant_observation<E, const N: usize, const OBS: usize, const ACT: usize>() -> impl Fn(&[f64; N]) -> [f32; OBS]
where
    E: Env<OBS, ACT>,
{
    const {
        assert!(
            E::MEASUREMENTS == N,
            "the controller's N is not the plant's MEASUREMENTS"
        )
    };
    |measured: &[f64; N]| E::observe(measured)
}

/// The control loop's state for `N` measurements, `OBS` observations and `M` commands: the
/// frame assembler (`BUF` bytes, at least [`wire::frame_len`]`(N, M)`, checked at compile time),
/// the error counter, the observation function and the policy.
pub struct Controller<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize> {
    reader: FrameReader<BUF>,
    errors: u32,
    last_seq: u32,
    observe: O,
    act: A,
}

impl<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize> core::fmt::Debug
    for Controller<O, A, N, OBS, M, BUF>
{
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Controller")
            .field("reader", &self.reader)
            .field("errors", &self.errors)
            .field("last_seq", &self.last_seq)
            .finish_non_exhaustive()
    }
}

impl<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize> Controller<O, A, N, OBS, M, BUF>
where
    O: Fn(&[f64; N]) -> [f32; OBS],
    A: Fn(&[f32; OBS]) -> [f32; M],
{
    /// A controller that has seen nothing yet: `observe` turns measurements into the policy's
    /// observation (e.g. [`plant_observation`]), `act` is the policy.
    pub const fn new(observe: O, act: A) -> Self {
        const {
            assert!(
                BUF >= wire::frame_len(N, M),
                "BUF is smaller than wire::frame_len(N, M)"
            )
        };
        Controller {
            reader: FrameReader::new(),
            errors: 0,
            last_seq: 0,
            observe,
            act,
        }
    }

    /// Bad chunks seen so far.
    pub fn errors(&self) -> u32 {
        self.errors
    }

    /// Feeds received bytes. For every complete chunk, `send` gets exactly one encoded
    /// [`ActuatorFrame`]: the policy's commands for a good frame, the safe action otherwise.
    pub fn feed(&mut self, bytes: &[u8], send: &mut impl FnMut(&[u8])) {
        for byte in bytes {
            let answer = match self.reader.push(*byte) {
                None => continue,
                Some(Chunk::Oversized) => Err(Status::Oversized),
                Some(Chunk::Frame([])) => Err(Status::Empty),
                Some(Chunk::Frame(chunk)) => match wire::decode::<SensorFrame<N>, BUF>(chunk) {
                    Ok(f) => Ok(f),
                    Err(wire::DecodeError::Crc) => Err(Status::BadCrc),
                    Err(wire::DecodeError::Malformed) => Err(Status::BadFrame),
                    Err(wire::DecodeError::WrongSize) => Err(Status::WrongSize),
                },
            };
            let frame = self.answer(answer);
            let mut out = [0u8; BUF];
            if let Ok(encoded) = wire::encode(&frame, &mut out) {
                send(encoded);
            }
        }
    }

    fn answer(&mut self, frame: Result<SensorFrame<N>, Status>) -> ActuatorFrame<M> {
        let frame = frame.and_then(|f| {
            if f.measured.iter().all(|m| m.is_finite()) {
                Ok(f)
            } else {
                Err(Status::NotFinite)
            }
        });
        match frame {
            Ok(f) => {
                self.last_seq = f.seq;
                ActuatorFrame {
                    seq: f.seq,
                    commands: (self.act)(&(self.observe)(&f.measured)),
                    status: Status::Ok,
                    errors: self.errors,
                }
            }
            Err(status) => {
                self.errors = self.errors.wrapping_add(1);
                ActuatorFrame::safe(self.last_seq, status, self.errors)
            }
        }
    }
}

/// A device's byte link to the rig: a UART, polled.
pub trait ByteLink {
    /// Waits for and returns the next received byte.
    fn read_byte(&mut self) -> u8;
    /// Sends all of `bytes`.
    fn write(&mut self, bytes: &[u8]);
}

/// The control loop of a device on a byte link: every received byte goes to the controller,
/// every answer frame back out, forever.
pub fn serve<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize>(
    mut controller: Controller<O, A, N, OBS, M, BUF>,
    link: &mut impl ByteLink,
) -> !
where
    O: Fn(&[f64; N]) -> [f32; OBS],
    A: Fn(&[f32; OBS]) -> [f32; M],
{
    loop {
        let byte = link.read_byte();
        controller.feed(&[byte], &mut |frame| link.write(frame));
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use dtpo_core::env::Pendulum;
    use dtpo_core::wire::MAX_FRAME;
    use dtpo_core::wire::{Answer, decode_commands};
    use std::vec::Vec;

    /// Feeds `bytes`, returns every answer with its commands.
    fn answers<O, A, const N: usize, const OBS: usize, const M: usize, const BUF: usize>(
        c: &mut Controller<O, A, N, OBS, M, BUF>,
        bytes: &[u8],
    ) -> Vec<(Answer, [f32; M])>
    where
        O: Fn(&[f64; N]) -> [f32; OBS],
        A: Fn(&[f32; OBS]) -> [f32; M],
    {
        let mut out = Vec::new();
        c.feed(bytes, &mut |frame| {
            let mut commands = [f32::NAN; M];
            let answer = decode_commands(&mut frame.to_vec(), &mut commands).unwrap();
            out.push((answer, commands));
        });
        out
    }

    fn sensor<const N: usize>(seq: u32, measured: [f64; N]) -> Vec<u8> {
        let mut buf = [0u8; 128];
        wire::encode(&SensorFrame { seq, measured }, &mut buf).unwrap().to_vec()
    }

    #[test]
    fn frames_of_another_size_or_a_bad_crc_get_the_safe_action_and_are_counted() {
        // Pendulum's observation, and a policy that reads all of it
        let policy = |o: &[f32; 3]| [o[0] + 2.0 * o[1] - o[2]];
        let torque = |theta: f64, theta_dot: f64| policy(&Pendulum::observe(&[theta, theta_dot]))[0];
        let mut c: Controller<_, _, 2, 3, 1, MAX_FRAME> =
            Controller::new(plant_observation::<Pendulum, 2, 3, 1>(), policy);
        let good = answers(&mut c, &sensor(1, [0.5, -1.0]));
        assert_eq!(good.len(), 1);
        assert_eq!((good[0].0.seq, good[0].0.status, good[0].0.errors), (1, Status::Ok, 0));
        assert_eq!(good[0].1, [torque(0.5, -1.0)]);
        let mut bad_crc = sensor(2, [1.1, 2.3]);
        bad_crc[5] ^= 0x01; // inside θ's mantissa (1.1 has no zero byte: no COBS code there)
        let cases: [(Vec<u8>, Status); 4] = [
            (sensor(3, [0.5, -1.0, 2.0]), Status::WrongSize),
            (sensor(4, [0.5]), Status::BadFrame),
            (bad_crc, Status::BadCrc),
            (sensor(5, [f64::NAN, 0.0]), Status::NotFinite),
        ];
        for (i, (bytes, status)) in cases.into_iter().enumerate() {
            let got = answers(&mut c, &bytes);
            assert_eq!(got.len(), 1, "{status:?}");
            let (answer, commands) = got[0];
            // the safe action, for the last good frame, counted
            assert_eq!((answer.seq, answer.status, answer.errors), (1, status, i as u32 + 1));
            assert_eq!(commands, [0.0]);
        }
        let again = answers(&mut c, &sensor(6, [0.5, -1.0]));
        assert_eq!(
            (again[0].0.seq, again[0].0.status, again[0].0.errors),
            (6, Status::Ok, 4)
        );
        assert_eq!(c.errors(), 4);
    }

    #[test]
    fn a_controller_of_other_sizes_reads_and_answers_its_own() {
        // 4 measurements, observed as their sum and difference, answered with 3 commands
        let observe = |m: &[f64; 4]| [(m[0] + m[1]) as f32, (m[2] - m[3]) as f32];
        let act = |o: &[f32; 2]| [o[0], o[1], o[0] * o[1]];
        let mut c: Controller<_, _, 4, 2, 3, { wire::frame_len(4, 3) }> = Controller::new(observe, act);
        let got = answers(&mut c, &sensor(9, [1.0, 2.0, 5.0, 1.5]));
        assert_eq!((got[0].0.status, got[0].1), (Status::Ok, [3.0, 3.5, 10.5]));
        // Pendulum's frames are not its own
        let got = answers(&mut c, &sensor(10, [1.0, 2.0]));
        assert_eq!((got[0].0.status, got[0].1), (Status::BadFrame, [0.0; 3]));
    }
}
