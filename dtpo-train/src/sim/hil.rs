//! The hardware-in-the-loop rig, simulated: any [`Plant`] on this side (a registered one or the
//! caller's), the firmware on the other end of a byte stream, talking in `dtpo_core::wire`
//! frames. The stream is a [`Transport`]: a host program's stdin and stdout (the x86-64
//! freestanding firmware), or a microcontroller's UART in QEMU (a Cortex-M firmware's ELF,
//! QEMU's `-serial stdio` chardev on QEMU's own stdin and stdout). The frames, the checks and the
//! noise are the same for both.
//!
//! Each control step sends one sensor frame with the plant's measurements
//! ([`Plant::measure`]: Pendulum's exact θ and θ̇) and waits for the answer to every chunk it
//! sent; the commands of an `Ok` answer for the frame's sequence number are applied, anything else
//! means the safe action (all commands zero). With [`Noise`], frames are corrupted on the way, the
//! way a bad cable would, to check that the firmware recovers.

use crate::rng::TrainRng;
use crate::sim::plant::{Plant, PlantState};
use anyhow::{Context, Result, bail};
use dtpo_core::env::ActionSpace;
use dtpo_core::wire::{self, Answer, MAX_FRAME, Sensors, Status};
use rand_core::{Rng, SeedableRng};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

/// How long the rig waits for an answer before declaring the firmware hung.
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// Corruption injected into the sensor stream.
#[derive(Clone, Copy, Debug)]
pub struct Noise {
    /// Probability that a control step's frame is corrupted.
    pub rate: f64,
    /// Seed of the corruption.
    pub seed: u64,
}

/// What one flight reported.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlightReport {
    /// Undiscounted return per episode.
    pub returns: Vec<f64>,
    /// Control steps flown.
    pub steps: u64,
    /// Chunks sent that were corrupted on purpose.
    pub corrupted: u64,
    /// Answers with a non-`Ok` status.
    pub safe_answers: u64,
    /// The firmware's error counter at the end.
    pub firmware_errors: u32,
    /// Good frames whose answer was not `Ok` or not for that frame (must stay 0).
    pub missed_good_frames: u64,
    /// Wall seconds of the control loop.
    pub seconds: f64,
    /// Every byte sent to the firmware, in order (to replay it under a profiler).
    pub sent: Vec<u8>,
}

/// How the rig reaches the firmware.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Transport {
    /// The firmware is a host program (the x86-64 freestanding firmware): frames over its stdin
    /// and stdout; at the end its stdin is closed and it must exit 0.
    #[default]
    Process,
    /// The firmware is an ELF for an emulated board: `qemu-system-arm -M <machine> -kernel
    /// <firmware>`, frames over the board's first UART (QEMU's `-serial stdio`); a firmware
    /// never exits, so at the end QEMU must still be running, and is stopped.
    Qemu {
        /// The QEMU machine (`mps2-an386`: Cortex-M4F; `microbit`: Cortex-M0).
        machine: String,
    },
}

struct Link {
    child: Child,
    stdin: Option<ChildStdin>,
    answers: Receiver<Vec<u8>>,
    transport: Transport,
}

impl Link {
    fn spawn(transport: &Transport, firmware: &Path) -> Result<Self> {
        let mut command = match transport {
            Transport::Process => Command::new(firmware),
            Transport::Qemu { machine } => {
                let mut qemu = Command::new("qemu-system-arm");
                qemu.args([
                    "-M", machine, "-display", "none", "-monitor", "none", "-serial", "stdio", "-kernel",
                ])
                .arg(firmware);
                qemu
            }
        };
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| match transport {
                Transport::Process => format!("{}: cannot start the firmware", firmware.display()),
                Transport::Qemu { .. } => "cannot start qemu-system-arm (apt-get install qemu-system-arm)".into(),
            })?;
        let stdout = child.stdout.take().context("firmware stdout")?;
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut reader = BufReader::new(stdout);
            loop {
                let mut chunk = Vec::new();
                match reader.read_until(0, &mut chunk) {
                    Ok(0) | Err(_) => break,
                    // A lone delimiter (an empty COBS frame) carries no answer: a device may send
                    // one to resynchronise its receiver, or priming its UART (the microbit's).
                    Ok(_) if chunk == [0] => {}
                    Ok(_) => {
                        if tx.send(chunk).is_err() {
                            break;
                        }
                    }
                }
            }
        });
        let stdin = child.stdin.take();
        Ok(Link {
            child,
            stdin,
            answers: rx,
            transport: transport.clone(),
        })
    }

    fn send(&mut self, bytes: &[u8]) -> Result<()> {
        let stdin = self.stdin.as_mut().context("firmware stdin closed")?;
        stdin.write_all(bytes).context("writing to the firmware")?;
        stdin.flush().context("writing to the firmware")
    }

    /// The next answer, its commands written into `commands`.
    fn answer(&mut self, commands: &mut [f32]) -> Result<Answer> {
        let mut chunk = match self.answers.recv_timeout(ANSWER_TIMEOUT) {
            Ok(c) => c,
            Err(RecvTimeoutError::Timeout) => bail!("the firmware did not answer within {ANSWER_TIMEOUT:?}"),
            Err(RecvTimeoutError::Disconnected) => bail!("the firmware closed its output (crashed?)"),
        };
        wire::decode_commands(&mut chunk, commands).map_err(|e| {
            anyhow::anyhow!(
                "undecodable answer from the firmware ({e:?}): not an actuator frame of {} command(s); built for another plant?",
                commands.len()
            )
        })
    }

    fn finish(mut self) -> Result<()> {
        if let Transport::Qemu { .. } = self.transport {
            if let Some(status) = self.child.try_wait().context("waiting for QEMU")? {
                bail!("QEMU exited with {status} during the flight");
            }
            self.child.kill().context("stopping QEMU")?;
            self.child.wait().context("waiting for QEMU")?;
            return Ok(());
        }
        drop(self.stdin.take());
        let status = self.child.wait().context("waiting for the firmware")?;
        if !status.success() {
            bail!("the firmware exited with {status}");
        }
        Ok(())
    }
}

/// Corrupts one encoded frame in one of four ways; returns the bytes to send. `oversized` is the
/// length of the oversized chunk (longer than any controller's buffer for this frame).
fn corrupt(frame: &[u8], oversized: usize, rng: &mut TrainRng) -> Vec<u8> {
    let body = &frame[..frame.len() - 1];
    let nonzero = |rng: &mut TrainRng| (rng.next_u32() % 255 + 1) as u8;
    match rng.next_u32() % 4 {
        // flip bits inside the frame (keeping the delimiter where it is)
        0 => {
            let mut b = body.to_vec();
            let i = (rng.next_u32() as usize) % b.len();
            b[i] ^= nonzero(rng);
            if b[i] == 0 {
                b[i] = 1;
            }
            b.push(0);
            b
        }
        // truncated: the tail of the frame lost
        1 => {
            let keep = (rng.next_u32() as usize) % body.len();
            let mut b = body[..keep].to_vec();
            b.push(0);
            b
        }
        // garbage chunk in front of the real frame
        2 => {
            let n = 1 + (rng.next_u32() as usize) % 40;
            let mut b: Vec<u8> = (0..n).map(|_| nonzero(rng)).collect();
            b.push(0);
            b.extend_from_slice(frame);
            b
        }
        // an oversized chunk in front of the real frame
        _ => {
            let mut b: Vec<u8> = (0..oversized).map(|_| nonzero(rng)).collect();
            b.push(0);
            b.extend_from_slice(frame);
            b
        }
    }
}

/// The command of a discrete plant must be an action index: anything else would panic the
/// plant, so it is the firmware's error.
fn check_command(actions: &ActionSpace<Vec<f32>>, commands: &[f32]) -> Result<()> {
    if let (ActionSpace::Discrete(n), [c]) = (actions, commands)
        && !(c.fract() == 0.0 && (0.0..*n as f32).contains(c))
    {
        bail!("the firmware answered action {c}, not an index below {n}");
    }
    Ok(())
}

/// Flies one episode per start state of `plant` through the firmware program at `firmware`
/// ([`Transport::Process`]), which must read `plant.measurement_dim()` measurements and answer
/// `plant.action_space().dim()` commands.
pub fn fly(firmware: &Path, plant: &dyn Plant, starts: &[PlantState], noise: Option<Noise>) -> Result<FlightReport> {
    fly_over(&Transport::Process, firmware, plant, starts, noise)
}

/// [`fly`] over any [`Transport`]: the same frames and checks whatever carries them.
pub fn fly_over(
    transport: &Transport,
    firmware: &Path,
    plant: &dyn Plant,
    starts: &[PlantState],
    noise: Option<Noise>,
) -> Result<FlightReport> {
    let mut env = plant.clone_box();
    let actions = plant.action_space();
    let mut measured = vec![0.0f64; plant.measurement_dim()];
    let mut commands = vec![0.0f32; actions.dim()];
    let mut obs = vec![0.0f32; plant.obs_dim()];
    let frame_len = wire::sensor_frame_len(measured.len());
    // Longer than the Pendulum firmware's 64-byte buffer (as before), and than any buffer a
    // controller for these sizes may choose up to 3 times what it needs.
    let oversized = 3 * MAX_FRAME.max(wire::frame_len(measured.len(), commands.len()));
    let (mut scratch, mut buf) = (vec![0u8; frame_len], vec![0u8; frame_len]);
    let mut link = Link::spawn(transport, firmware)?;
    let mut report = FlightReport::default();
    let mut noise_rng = TrainRng::seed_from_u64(noise.map_or(0, |n| n.seed));
    let clock = Instant::now();
    let mut seq = 0u32;
    for start in starts {
        env.restore(start)
            .map_err(|e| anyhow::anyhow!("a start state of {}: {e}", plant.id()))?;
        let mut ret = 0.0;
        loop {
            seq = seq.wrapping_add(1);
            env.measure(&mut measured);
            let frame = Sensors {
                seq,
                measured: &measured,
            };
            let encoded = wire::encode_with(&frame, &mut scratch, &mut buf)
                .context("encoding a sensor frame")?
                .to_vec();
            let corrupted = noise.is_some_and(|n| ((noise_rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64) < n.rate);
            let bytes = if corrupted {
                corrupt(&encoded, oversized, &mut noise_rng)
            } else {
                encoded.clone()
            };
            report.corrupted += u64::from(corrupted);
            link.send(&bytes)?;
            report.sent.extend_from_slice(&bytes);
            // One answer per delimiter sent.
            let mut action = None;
            for _ in 0..bytes.iter().filter(|b| **b == 0).count() {
                let answer = link.answer(&mut commands)?;
                if answer.status == Status::Ok && answer.seq == seq {
                    action = Some(commands.clone());
                } else {
                    report.safe_answers += 1;
                    if commands.iter().any(|c| *c != 0.0) {
                        bail!(
                            "a {:?} answer carried commands {commands:?}, not the safe action",
                            answer.status
                        );
                    }
                }
                report.firmware_errors = answer.errors;
            }
            // An intact frame (possibly behind injected garbage) must be answered normally.
            let frame_intact = bytes.ends_with(&encoded);
            if frame_intact && action.is_none() {
                report.missed_good_frames += 1;
                if report.steps == 0 && !corrupted {
                    bail!(
                        "the firmware refused the first sensor frame of {} ({} measurement(s)); built for another plant?",
                        plant.id(),
                        measured.len()
                    );
                }
            }
            let action = action.unwrap_or_else(|| vec![0.0; commands.len()]);
            check_command(&actions, &action)?;
            let step = env.step(&action, &mut obs);
            ret += step.reward;
            report.steps += 1;
            if step.done() {
                break;
            }
        }
        report.returns.push(ret);
    }
    report.seconds = clock.elapsed().as_secs_f64();
    link.finish()?;
    Ok(report)
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use dtpo_core::wire::Commands;
    use std::os::unix::fs::PermissionsExt;

    /// The microbit's firmware sends one `0x00` at start-up (its UART's second priming write,
    /// docs/cortex-m.md): an empty COBS frame, which the rig must skip, not take for an answer
    /// (it would not decode). A stand-in firmware sends that byte, then one answer.
    #[test]
    fn a_lone_delimiter_is_no_answer() {
        let dir = tempfile::tempdir().unwrap();
        let answer = Commands {
            seq: 7,
            commands: &[0.5],
            status: Status::Ok,
            errors: 0,
        };
        let (mut scratch, mut buf) = ([0u8; 64], [0u8; 64]);
        let mut bytes = vec![0u8];
        bytes.extend_from_slice(wire::encode_with(&answer, &mut scratch, &mut buf).unwrap());
        std::fs::write(dir.path().join("answers.bin"), &bytes).unwrap();
        let firmware = dir.path().join("firmware.sh");
        std::fs::write(
            &firmware,
            "#!/bin/sh\ncat \"$(dirname \"$0\")/answers.bin\"\nexec cat > /dev/null\n",
        )
        .unwrap();
        std::fs::set_permissions(&firmware, std::fs::Permissions::from_mode(0o755)).unwrap();

        let mut link = Link::spawn(&Transport::Process, &firmware).unwrap();
        let mut commands = [0.0f32];
        let got = link.answer(&mut commands).unwrap();
        assert_eq!(
            got,
            Answer {
                seq: 7,
                status: Status::Ok,
                errors: 0
            }
        );
        assert_eq!(commands, [0.5]);
        link.finish().unwrap();
    }
}
