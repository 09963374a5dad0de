//! The closed loop on the emulated core: dtpo-core's Pendulum and dtpo-train's evaluation on
//! this side, the generated policy on the other end of QEMU's serial port (`cortex-m/uart.rs`).
//!
//! The plant loop is `dtpo_train::sim::rollout::evaluate_with`, the project's one evaluation
//! protocol, with a controller that asks the emulated core at every step; the expected returns
//! are `dtpo_train::sim::rollout::evaluate` on the same start states, which is what `dtpo-train eval`
//! prints. The frame (documented in `cortex-m/README.md`) is fixed-size binary: a request is the
//! tag `a` (`act`, f32 words) or `f` (`act_fixed`, i32 words), a sequence byte and the tree's
//! input, `OBS_DIM` little-endian words; the answer repeats the tag and the sequence byte and
//! carries `ACT_DIM` words; `q` ends the emulation. The firmware's own frames
//! (`dtpo_core::wire`) need dtpo-core on the device, which rustc 1.63 cannot build.

use anyhow::{Context, Result, anyhow, bail};
use dtpo_core::fixed::FixedPoint;
use dtpo_train::sim::hil::ANSWER_TIMEOUT;
use dtpo_train::sim::policy::tree_input;
use dtpo_train::sim::rollout::final_start_states;
use dtpo_train::sim::rollout::{evaluate, evaluate_with};
use dtpo_train::store::artifacts::{LoadedTree, read_policy};
use std::io::{Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Instant;

/// QEMU with the UART harness, its serial port on our pipes.
struct Uart {
    child: Child,
    stdin: ChildStdin,
    bytes: Receiver<u8>,
    seq: u8,
}

impl Uart {
    fn spawn(command: &[String]) -> Result<Uart> {
        let mut child = Command::new(&command[0])
            .args(&command[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start {}", command[0]))?;
        let mut stdout = child.stdout.take().context("QEMU's stdout")?;
        let stdin = child.stdin.take().context("QEMU's stdin")?;
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 256];
            while let Ok(n @ 1..) = stdout.read(&mut buf) {
                if buf[..n].iter().any(|b| tx.send(*b).is_err()) {
                    break;
                }
            }
        });
        Ok(Uart {
            child,
            stdin,
            bytes: rx,
            seq: 0,
        })
    }

    fn byte(&self) -> Result<u8> {
        match self.bytes.recv_timeout(ANSWER_TIMEOUT) {
            Ok(b) => Ok(b),
            Err(RecvTimeoutError::Timeout) => bail!("the emulated core did not answer within {ANSWER_TIMEOUT:?}"),
            Err(RecvTimeoutError::Disconnected) => bail!("QEMU closed the serial port (did the harness fail?)"),
        }
    }

    /// One request and its answer: `words` in, `n_out` words back.
    fn call(&mut self, tag: u8, words: &[u32], n_out: usize) -> Result<Vec<u32>> {
        self.seq = self.seq.wrapping_add(1);
        let mut frame = vec![tag, self.seq];
        frame.extend(words.iter().flat_map(|w| w.to_le_bytes()));
        self.stdin.write_all(&frame).context("writing to QEMU's serial port")?;
        self.stdin.flush().context("writing to QEMU's serial port")?;
        let (t, s) = (self.byte()?, self.byte()?);
        if (t, s) != (tag, self.seq) {
            bail!(
                "answer {:?}/{s} to request {:?}/{}: the stream is out of step",
                t as char,
                tag as char,
                self.seq
            );
        }
        (0..n_out)
            .map(|_| {
                Ok(u32::from_le_bytes([
                    self.byte()?,
                    self.byte()?,
                    self.byte()?,
                    self.byte()?,
                ]))
            })
            .collect()
    }

    fn quit(mut self) -> Result<()> {
        self.stdin.write_all(b"q").context("writing to QEMU's serial port")?;
        self.stdin.flush().context("writing to QEMU's serial port")?;
        let status = self.child.wait().context("waiting for QEMU")?;
        if !status.success() {
            bail!("QEMU exited with {status}");
        }
        Ok(())
    }
}

pub fn fly(tree: &Path, episodes: usize, fixed: bool, qemu: &[String]) -> Result<()> {
    let LoadedTree {
        policy,
        encoding,
        plant,
        doc,
    } = read_policy(tree)?;
    // The start states of `dtpo-train eval --seed S`, S the one the tree's final evaluation used.
    let seed = doc.training["final_evaluation"]["seed"].as_u64().unwrap_or(1);
    let starts = final_start_states(plant.as_ref(), seed, episodes);
    let fp: Option<FixedPoint> = match (fixed, encoding) {
        (false, _) => None,
        (true, Some(fp)) => Some(fp),
        // Its rounded leaves would not return what eval does.
        (true, None) => bail!("{}: act_fixed in the loop needs a fixed-point tree", tree.display()),
    };
    let mut uart = Uart::spawn(qemu)?;
    let mut failure = None;
    let mut steps = 0u64;
    let clock = Instant::now();
    let mut x = vec![0.0f32; plant.obs_dim()];
    let flown = evaluate_with(plant.as_ref(), &starts, 0.99, |obs, action| {
        steps += 1;
        let answer = match fp {
            // What the firmware's `act_fixed` path computes: the quantized observation in, the
            // quantized torque back, dequantized.
            Some(fp) => {
                let q: Vec<u32> = obs.iter().map(|x| fp.quantize(*x) as u32).collect();
                uart.call(b'f', &q, 1).map(|w| fp.dequantize(w[0] as i32))
            }
            // The tree's input as the trainer sees it (quantized and read back for a
            // fixed-point tree), the f32 torque back.
            None => {
                x.copy_from_slice(obs);
                tree_input(&mut x, encoding);
                let bits: Vec<u32> = x.iter().map(|v| v.to_bits()).collect();
                uart.call(b'a', &bits, 1).map(|w| f32::from_bits(w[0]))
            }
        };
        action[0] = answer.unwrap_or_else(|e| {
            failure.get_or_insert_with(|| anyhow!("step {steps}: {e:#}"));
            0.0
        });
    });
    let seconds = clock.elapsed().as_secs_f64();
    if let Some(e) = failure {
        return Err(e);
    }
    uart.quit()?;
    let expected = evaluate(plant.as_ref(), &policy, encoding, &starts, 0.99);
    let function = if fixed { "act_fixed" } else { "act" };
    for (i, (a, b)) in expected.returns.iter().zip(&flown.returns).enumerate() {
        if a.to_bits() != b.to_bits() {
            bail!(
                "{}: {function}: episode {i}: return {b} on the emulated core, {a} from dtpo-train eval \
                 (`dtpo-train eval {} --episodes {episodes} --seed {seed} --per-episode`)",
                tree.display(),
                tree.display()
            );
        }
    }
    println!(
        "{}: {function} on the emulated core: {} episodes, {steps} control steps in {seconds:.1} s, mean return {:.4}, \
         every return bit-equal to `dtpo-train eval --episodes {episodes} --seed {seed}`",
        tree.display(),
        flown.returns.len(),
        flown.mean_return()
    );
    Ok(())
}
