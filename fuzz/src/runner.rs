//! Runs a reader over N inputs: counts acceptances, rejections, panics (`catch_unwind` per
//! input), inputs over the time bound and over the allocation bound; a watchdog ends the process
//! on an input that does not return.

use crate::counting::{self, peak_of};
use crate::mutate::FuzzRng;
use crate::targets::{Bound, Reader};
use rand_core::SeedableRng;
use std::cell::RefCell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// An input that broke a rule, kept to be shown and replayed (`--only`).
#[derive(Clone, Debug)]
pub struct Finding {
    /// Its index in the run (with the run's seed it regenerates the input).
    pub index: u64,
    /// What happened.
    pub what: String,
    /// The input.
    pub input: Vec<u8>,
}

/// What a run of one reader found.
#[derive(Clone, Debug)]
pub struct Report {
    /// The reader's name.
    pub name: &'static str,
    /// The function it calls.
    pub about: &'static str,
    /// Inputs tried.
    pub inputs: u64,
    /// Accepted.
    pub accepted: u64,
    /// Refused with an error.
    pub rejected: u64,
    /// Panicked.
    pub panics: u64,
    /// Took longer than the time bound.
    pub hangs: u64,
    /// Allocated more than the bound.
    pub over_bound: u64,
    /// The longest input's time.
    pub max_time: Duration,
    /// The most bytes allocated at once by one input.
    pub peak_bytes: usize,
    /// The length of that input.
    pub peak_len: usize,
    /// The largest share of its bound one input used.
    pub worst_share: f64,
    /// The bound.
    pub bound: Bound,
    /// The longest input tried.
    pub max_len: usize,
    /// Wall time of the run.
    pub wall: Duration,
    /// The first few inputs that broke a rule.
    pub findings: Vec<Finding>,
}

impl Report {
    /// No panic, no hang, nothing over the allocation bound.
    pub fn clean(&self) -> bool {
        self.panics == 0 && self.hangs == 0 && self.over_bound == 0
    }
}

/// How a run goes.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    /// Inputs to try.
    pub inputs: u64,
    /// The run's seed: input `i` is a pure function of the seed, the reader and `i`.
    pub seed: u64,
    /// An input that takes longer counts as a hang.
    pub hang: Duration,
    /// Only this input (replay).
    pub only: Option<u64>,
}

thread_local! {
    /// Set while a fuzz input runs: its panics are recorded instead of printed.
    static QUIET: RefCell<Option<String>> = const { RefCell::new(None) };
}

fn install_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let quiet = QUIET.with(|q| {
                let mut q = q.borrow_mut();
                match q.as_mut() {
                    Some(slot) => {
                        *slot = info.to_string();
                        true
                    }
                    None => false,
                }
            });
            if !quiet {
                default(info);
            }
        }));
    });
}

/// The random source of input `index` of `reader` in a run seeded `seed`.
pub fn input_rng(reader: &str, seed: u64, index: u64) -> FuzzRng {
    let name = reader.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    FuzzRng::seed_from_u64(seed ^ name ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// Runs `reader` as `settings` say.
pub fn run(reader: &dyn Reader, settings: Settings) -> Report {
    install_hook();
    let bound = reader.bound();
    let mut r = Report {
        name: reader.name(),
        about: reader.about(),
        inputs: 0,
        accepted: 0,
        rejected: 0,
        panics: 0,
        hangs: 0,
        over_bound: 0,
        max_time: Duration::ZERO,
        peak_bytes: 0,
        peak_len: 0,
        worst_share: 0.0,
        bound,
        max_len: 0,
        wall: Duration::ZERO,
        findings: Vec::new(),
    };
    let watch = Watchdog::start(reader.name(), settings);
    let started = Instant::now();
    let mut bytes = Vec::new();
    let indices = match settings.only {
        Some(i) => i..i + 1,
        None => 0..settings.inputs,
    };
    for index in indices {
        let mut rng = input_rng(reader.name(), settings.seed, index);
        let seed = reader.generate(&mut rng, &mut bytes);
        watch.begin(index);
        counting::set_input(reader.name(), index);
        let t0 = Instant::now();
        QUIET.with(|q| *q.borrow_mut() = Some(String::new()));
        let (outcome, peak) = peak_of(|| catch_unwind(AssertUnwindSafe(|| reader.read(&bytes, seed))));
        let message = QUIET.with(|q| q.borrow_mut().take()).unwrap_or_default();
        let dt = t0.elapsed();
        watch.end();
        r.inputs += 1;
        r.max_len = r.max_len.max(bytes.len());
        r.max_time = r.max_time.max(dt);
        let mut finding = None;
        match outcome {
            Ok(true) => r.accepted += 1,
            Ok(false) => r.rejected += 1,
            Err(_) => {
                r.panics += 1;
                finding = Some(format!("panic: {message}"));
            }
        }
        if dt > settings.hang {
            r.hangs += 1;
            finding.get_or_insert_with(|| format!("took {dt:?}"));
        }
        let limit = bound.at(bytes.len());
        if peak > r.peak_bytes {
            (r.peak_bytes, r.peak_len) = (peak, bytes.len());
        }
        let share = if limit == 0 {
            if peak == 0 { 0.0 } else { f64::INFINITY }
        } else {
            peak as f64 / limit as f64
        };
        r.worst_share = r.worst_share.max(share);
        if peak > limit {
            r.over_bound += 1;
            finding.get_or_insert_with(|| {
                format!("allocated {peak} bytes for {} input bytes (bound {bound})", bytes.len())
            });
        }
        if settings.only.is_some() {
            // a replay shows its input whatever happened
            finding.get_or_insert_with(|| format!("replayed: accepted {}", r.accepted > 0));
        }
        if let Some(what) = finding
            && r.findings.len() < 5
        {
            r.findings.push(Finding {
                index,
                what,
                input: bytes.clone(),
            });
        }
    }
    r.wall = started.elapsed();
    r
}

/// Ends the process when one input runs for ten times the hang bound (at least 10 s): a reader
/// that never returns cannot be caught, only reported.
struct Watchdog {
    state: Arc<(AtomicU64, AtomicU64, AtomicBool)>,
    epoch: Instant,
}

impl Watchdog {
    fn start(name: &'static str, settings: Settings) -> Self {
        let state = Arc::new((AtomicU64::new(0), AtomicU64::new(0), AtomicBool::new(false)));
        let epoch = Instant::now();
        let limit = (settings.hang * 10).max(Duration::from_secs(10));
        let s = Arc::clone(&state);
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(200));
                let (since, index, done) = (&s.0, &s.1, &s.2);
                if done.load(Ordering::Relaxed) {
                    return;
                }
                let t = since.load(Ordering::Relaxed);
                if t != 0 && epoch.elapsed().saturating_sub(Duration::from_nanos(t)) > limit {
                    let i = index.load(Ordering::Relaxed);
                    eprintln!(
                        "dtpo-fuzz: {name}: input {i} has run for more than {limit:?}: a hang. \
                         Replay it with: cargo run --release -p dtpo-fuzz -- --target {name} --seed {} --only {i}",
                        settings.seed
                    );
                    std::process::exit(3);
                }
            }
        });
        Watchdog { state, epoch }
    }

    fn begin(&self, index: u64) {
        self.state.1.store(index, Ordering::Relaxed);
        let t = u64::try_from(self.epoch.elapsed().as_nanos())
            .unwrap_or(u64::MAX)
            .max(1);
        self.state.0.store(t, Ordering::Relaxed);
    }

    fn end(&self) {
        self.state.0.store(0, Ordering::Relaxed);
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.state.2.store(true, Ordering::Relaxed);
    }
}

/// The figures of some runs as a Markdown table.
pub fn table(reports: &[Report]) -> String {
    let mut out = String::from(
        "| reader | inputs | accepted | rejected | panics | hangs | max time / input | peak alloc / input | bound (len = input bytes) | over bound |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---|---:|\n",
    );
    for r in reports {
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {} | {} µs | {} B (input of {} B) | {} | {} |\n",
            r.name,
            r.inputs,
            r.accepted,
            r.rejected,
            r.panics,
            r.hangs,
            r.max_time.as_micros(),
            r.peak_bytes,
            r.peak_len,
            r.bound,
            r.over_bound
        ));
    }
    out
}

/// The findings of a run, with the inputs in hex (the first 512 bytes).
pub fn findings(r: &Report, seed: u64) -> String {
    let mut out = String::new();
    for f in &r.findings {
        let hex: String = f.input.iter().take(512).map(|b| format!("{b:02x}")).collect();
        out.push_str(&format!(
            "{}: input {} ({} bytes): {}\n  replay: cargo run --release -p dtpo-fuzz -- --target {} --seed {seed} --only {}\n  {hex}{}\n",
            r.name,
            f.index,
            f.input.len(),
            f.what,
            r.name,
            f.index,
            if f.input.len() > 512 { "…" } else { "" }
        ));
    }
    out
}
