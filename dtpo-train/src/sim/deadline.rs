//! The gymnasium bridge's replies, read with a deadline: a bridge that stops answering (an
//! environment whose `step` never returns, a Python that stopped reading) cannot hang the
//! trainer.
//!
//! The bridge's stdout is read frame by frame (`u32` length, status byte, payload), each read
//! preceded by a `poll(2)` that waits at most until the request's deadline
//! (`FrameReader::recv`, internal to the crate); past it the bridge is killed.
//!
//! The deadline is [`GymOptions::timeout`]: given to
//! [`GymPlant::spawn_with`](crate::sim::gym::GymPlant::spawn_with), or else the process-wide
//! default ([`default_timeout`]), 60 s unless `$DTPO_BRIDGE_TIMEOUT` (seconds) or
//! [`set_default_timeout`] (`dtpo-train --bridge-timeout`) says otherwise: plants made by name
//! deep inside a resume or an `eval` get it too.
//!
//! [`GymOptions::workers`] (the bridge's worker processes) has a process-wide default the same
//! way: [`set_default_workers`] (`dtpo-train --bridge-workers`), else `$DTPO_BRIDGE_WORKERS`,
//! else the environment's own ([`measured_workers`]: 2 on the landers, 1 elsewhere).

use rustix::event::{PollFd, PollFlags, Timespec, poll};
use std::io::{BufReader, Read};
use std::os::fd::AsFd;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The default deadline of a bridge request.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(60);

/// The first request (Python starting, importing gymnasium, making the environment) waits at
/// least this long, whatever the deadline.
pub const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);

/// The environment variable giving the default deadline in seconds.
pub const TIMEOUT_VAR: &str = "DTPO_BRIDGE_TIMEOUT";

/// 0: not set by [`set_default_timeout`].
static DEFAULT_MILLIS: AtomicU64 = AtomicU64::new(0);

/// Sets the deadline of the bridges this process starts from now on without [`GymOptions`].
pub fn set_default_timeout(timeout: Duration) {
    let millis = u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX).max(1);
    DEFAULT_MILLIS.store(millis, Ordering::SeqCst);
}

/// The deadline of a bridge started without [`GymOptions`]: [`set_default_timeout`]'s, else
/// `$DTPO_BRIDGE_TIMEOUT` seconds, else [`DEFAULT_TIMEOUT`].
pub fn default_timeout() -> Duration {
    match DEFAULT_MILLIS.load(Ordering::SeqCst) {
        0 => std::env::var(TIMEOUT_VAR)
            .ok()
            .and_then(|s| parse_seconds(&s).ok())
            .unwrap_or(DEFAULT_TIMEOUT),
        ms => Duration::from_millis(ms),
    }
}

/// A deadline in seconds (`60`, `2.5`), positive and finite.
pub fn parse_seconds(text: &str) -> Result<Duration, String> {
    let secs: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?}: expected a number of seconds"))?;
    if secs.is_finite() && secs > 0.0 && secs < 1e9 {
        Ok(Duration::from_secs_f64(secs))
    } else {
        Err(format!("{text:?}: expected a positive number of seconds"))
    }
}

/// The environment variable giving the default number of bridge workers.
pub const WORKERS_VAR: &str = "DTPO_BRIDGE_WORKERS";

/// 0: not set by [`set_default_workers`].
static DEFAULT_WORKERS: AtomicUsize = AtomicUsize::new(0);

/// Sets the worker processes of the bridges this process starts from now on without
/// [`GymOptions`] (at least 1).
pub fn set_default_workers(workers: usize) {
    DEFAULT_WORKERS.store(workers.max(1), Ordering::SeqCst);
}

/// The worker processes of a bridge started without [`GymOptions`] when neither
/// [`set_default_workers`] nor `$DTPO_BRIDGE_WORKERS` chose them.
pub const DEFAULT_WORKERS_COUNT: usize = 1;

/// The worker processes of a bridge of `gym_id` (a bare gymnasium id) started without
/// [`GymOptions`]: [`set_default_workers`]'s, else `$DTPO_BRIDGE_WORKERS`, else
/// [`measured_workers`].
pub fn default_workers_for(gym_id: &str) -> usize {
    chosen_workers().unwrap_or_else(|| measured_workers(gym_id))
}

/// [`default_workers_for`] an environment without a measured count: [`DEFAULT_WORKERS_COUNT`]
/// unless chosen.
pub fn default_workers() -> usize {
    chosen_workers().unwrap_or(DEFAULT_WORKERS_COUNT)
}

/// The workers [`set_default_workers`] or `$DTPO_BRIDGE_WORKERS` chose, if any.
fn chosen_workers() -> Option<usize> {
    match DEFAULT_WORKERS.load(Ordering::SeqCst) {
        0 => std::env::var(WORKERS_VAR).ok().and_then(|s| parse_workers(&s).ok()),
        n => Some(n),
    }
}

/// The bridge's workers measured best on `gym_id` when nothing chooses them: 2 on the landers
/// (Box2D's step is heavy: on the shared 2-core machine of
/// docs/measurements/2026-12-21-2core-amd-epyc/bridge-workers.md two workers stepped
/// LunarLander 45–51 % faster when a core was free, 5–14 % slower when other sessions took
/// both, and the discrete lander's route fits issue 19's 30 minutes only with both cores), 1
/// elsewhere (CartPole's step is as cheap as a message: two workers were always slower there).
pub fn measured_workers(gym_id: &str) -> usize {
    match gym_id {
        "LunarLander-v3" | "LunarLanderContinuous-v3" => 2,
        _ => DEFAULT_WORKERS_COUNT,
    }
}

/// A number of bridge workers: a whole number from 1 to 64.
pub fn parse_workers(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(n) if (1..=64).contains(&n) => Ok(n),
        _ => Err(format!("{text:?}: expected a number of worker processes from 1 to 64")),
    }
}

/// How a gymnasium bridge is run.
#[derive(Clone, Debug, PartialEq)]
pub struct GymOptions {
    /// How long one request may take before the bridge is killed and the plant fails.
    pub timeout: Duration,
    /// Python processes stepping the environments (at least 1): a [`Lockstep`] group's
    /// environments are split over them, so that several cores step the plant. Results do not
    /// depend on it. Workers beyond the first start when a group of two environments or more
    /// first needs them.
    ///
    /// [`Lockstep`]: crate::sim::plant::Lockstep
    pub workers: usize,
}

impl GymOptions {
    /// The process-wide [`default_timeout`] and `gym_id`'s [`default_workers_for`] (a bare
    /// gymnasium id).
    pub fn for_env(gym_id: &str) -> Self {
        GymOptions {
            timeout: default_timeout(),
            workers: default_workers_for(gym_id),
        }
    }
}

impl Default for GymOptions {
    /// The process-wide [`default_timeout`] and [`default_workers`].
    fn default() -> Self {
        GymOptions {
            timeout: default_timeout(),
            workers: default_workers(),
        }
    }
}

/// Why no reply came.
#[derive(Debug)]
pub(crate) enum RecvError {
    /// None within the deadline.
    Timeout,
    /// The pipe failed or closed (the process died).
    Io(std::io::Error),
}

/// The bridge's stdout, read frame by frame with a deadline: `poll(2)` waits (at most until the
/// deadline) whenever the buffer is empty, then a read takes what has come. The trainer's thread
/// waits itself, as it did in a blocking read: no thread hands the replies over.
#[derive(Debug)]
pub(crate) struct FrameReader<R> {
    pipe: BufReader<R>,
}

impl<R: Read + AsFd> FrameReader<R> {
    /// Reads frames from `pipe`.
    pub(crate) fn new(pipe: R) -> Self {
        FrameReader {
            pipe: BufReader::new(pipe),
        }
    }

    /// The next reply (status byte and payload) into `reply`, waiting at most `timeout` in all.
    #[cfg(test)]
    pub(crate) fn recv(&mut self, timeout: Duration, reply: &mut Vec<u8>) -> Result<u8, RecvError> {
        self.recv_by(Instant::now() + timeout, reply)
    }

    /// The next reply (status byte and payload) into `reply`, waiting at most until `deadline`
    /// (what has already arrived by then is read, even when the deadline has passed).
    pub(crate) fn recv_by(&mut self, deadline: Instant, reply: &mut Vec<u8>) -> Result<u8, RecvError> {
        let mut head = [0u8; 5];
        self.read_exact(&mut head, deadline)?;
        let n = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let Some(len) = n.checked_sub(1) else {
            return Err(RecvError::Io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "a reply of length 0 (no status byte)",
            )));
        };
        // Grown as the payload arrives, a chunk at a time: a length the bridge does not back
        // with bytes cannot make the trainer allocate 4 GiB.
        const CHUNK: usize = 1 << 16;
        reply.clear();
        while reply.len() < len {
            let start = reply.len();
            reply.resize(start + (len - start).min(CHUNK), 0);
            self.read_exact(&mut reply[start..], deadline)?;
        }
        Ok(head[4])
    }

    fn read_exact(&mut self, buf: &mut [u8], deadline: Instant) -> Result<(), RecvError> {
        let mut filled = 0;
        while filled < buf.len() {
            if self.pipe.buffer().is_empty() {
                self.wait(deadline)?;
            }
            match self.pipe.read(&mut buf[filled..]) {
                Ok(0) => return Err(RecvError::Io(std::io::ErrorKind::UnexpectedEof.into())),
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(RecvError::Io(e)),
            }
        }
        Ok(())
    }

    /// Until the pipe is readable (or closed: the read says so), or the deadline.
    fn wait(&self, deadline: Instant) -> Result<(), RecvError> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let wait = Timespec::try_from(left.min(Duration::from_secs(86_400)))
                .map_err(|_| RecvError::Io(std::io::ErrorKind::InvalidInput.into()))?;
            let mut fds = [PollFd::new(self.pipe.get_ref(), PollFlags::IN)];
            // Past the deadline the poll does not wait: a reply that came while another worker
            // was being read is still taken.
            match poll(&mut fds, Some(&wait)) {
                Ok(0) if left.is_zero() => return Err(RecvError::Timeout),
                Ok(0) => {}
                Ok(_) => return Ok(()),
                Err(rustix::io::Errno::INTR) => {}
                Err(e) => return Err(RecvError::Io(e.into())),
            }
        }
    }
}

/// "2 s", "0.5 s", "60 s".
pub(crate) fn seconds(d: Duration) -> String {
    format!("{} s", d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_arrive_and_silence_times_out() {
        let (r, mut w) = std::io::pipe().unwrap();
        let mut reader = FrameReader::new(r);
        let mut reply = Vec::new();
        use std::io::Write as _;
        w.write_all(&[3, 0, 0, 0, 0, b'a', b'b']).unwrap();
        assert_eq!(reader.recv(Duration::from_secs(5), &mut reply).unwrap(), 0);
        assert_eq!(reply, b"ab");
        let t = Instant::now();
        assert!(matches!(
            reader.recv(Duration::from_millis(50), &mut reply),
            Err(RecvError::Timeout)
        ));
        assert!(t.elapsed() < Duration::from_secs(5));
        drop(w);
        assert!(matches!(
            reader.recv(Duration::from_secs(5), &mut reply),
            Err(RecvError::Io(_))
        ));
    }

    #[test]
    fn deadlines_parse_as_positive_seconds() {
        assert_eq!(parse_seconds("2").unwrap(), Duration::from_secs(2));
        assert_eq!(parse_seconds("0.5").unwrap(), Duration::from_millis(500));
        for bad in ["0", "-1", "x", "inf", "NaN"] {
            assert!(parse_seconds(bad).is_err(), "{bad}");
        }
        assert_eq!(seconds(Duration::from_secs(2)), "2 s");
    }

    #[test]
    fn worker_counts_parse_from_1_to_64() {
        assert_eq!(parse_workers("1"), Ok(1));
        assert_eq!(parse_workers(" 2 "), Ok(2));
        assert_eq!(parse_workers("64"), Ok(64));
        for bad in ["0", "65", "-1", "x", "1.5", ""] {
            assert!(parse_workers(bad).is_err(), "{bad}");
        }
        assert!(default_workers() >= 1);
        assert_eq!(measured_workers("LunarLander-v3"), 2);
        assert_eq!(measured_workers("LunarLanderContinuous-v3"), 2);
        assert_eq!(measured_workers("CartPole-v1"), 1);
        // Nothing in the unit tests chooses the workers, so a plant gets its measured count
        // (unless the environment running the tests sets the variable).
        if std::env::var_os(WORKERS_VAR).is_none() {
            assert_eq!(default_workers_for("LunarLander-v3"), 2);
            assert_eq!(default_workers_for("CartPole-v1"), 1);
        }
    }
}
