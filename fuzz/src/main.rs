//! `dtpo-fuzz [--inputs N] [--target NAME]… [--seed S] [--jobs J] [--hang-ms MS] [--only I]`:
//! runs every reader of outside bytes (or the named ones) for N inputs each and prints inputs
//! tried, accepted, rejected, panics, hangs, the longest time and the peak allocation per input
//! against the reader's bound. Exit code 1 when anything broke a rule.

use dtpo_fuzz::runner::{self, Report, Settings};
use dtpo_fuzz::targets;
use std::sync::Mutex;
use std::time::{Duration, Instant};

fn usage() -> ! {
    eprintln!(
        "usage: dtpo-fuzz [--inputs N] [--target NAME]... [--seed S] [--jobs J] [--hang-ms MS] [--only I]\n\
         readers: tree-json, blob, wire, checkpoint, rpo-checkpoint, config-json, start-states, bridge"
    );
    std::process::exit(2)
}

fn number(v: Option<String>) -> u64 {
    v.and_then(|s| s.replace('_', "").parse().ok())
        .unwrap_or_else(|| usage())
}

fn main() {
    let mut settings = Settings {
        inputs: 1_000_000,
        seed: 1,
        hang: Duration::from_secs(1),
        only: None,
    };
    let mut names: Vec<String> = Vec::new();
    let mut jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--inputs" => settings.inputs = number(args.next()),
            "--seed" => settings.seed = number(args.next()),
            "--jobs" => jobs = number(args.next()).max(1) as usize,
            "--hang-ms" => settings.hang = Duration::from_millis(number(args.next())),
            "--only" => settings.only = Some(number(args.next())),
            "--target" => names.extend(args.next().unwrap_or_else(|| usage()).split(',').map(str::to_owned)),
            _ => usage(),
        }
    }
    let t0 = Instant::now();
    let mut readers = targets::all();
    eprintln!("dtpo-fuzz: seeds ready in {:.1} s", t0.elapsed().as_secs_f64());
    if !names.is_empty() {
        if let Some(n) = names.iter().find(|n| !readers.iter().any(|r| r.name() == n.as_str())) {
            eprintln!("dtpo-fuzz: no reader {n:?}");
            usage();
        }
        readers.retain(|r| names.iter().any(|n| n == r.name()));
    }
    // Readers run in parallel, `jobs` at a time, each on one thread (the allocation counts are
    // per thread).
    let queue = Mutex::new((0..readers.len()).collect::<Vec<_>>());
    let done: Mutex<Vec<(usize, Report)>> = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..jobs.min(readers.len()) {
            s.spawn(|| {
                loop {
                    let Some(i) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop() else {
                        return;
                    };
                    let r = runner::run(readers[i].as_ref(), settings);
                    eprintln!(
                        "dtpo-fuzz: {} done: {} inputs in {:.1} s",
                        r.name,
                        r.inputs,
                        r.wall.as_secs_f64()
                    );
                    done.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
                }
            });
        }
    });
    let mut reports = done.into_inner().unwrap_or_else(|e| e.into_inner());
    reports.sort_by_key(|(i, _)| *i);
    let reports: Vec<Report> = reports.into_iter().map(|(_, r)| r).collect();
    print!("{}", runner::table(&reports));
    for r in &reports {
        println!(
            "{}: {} — {:.1} s, inputs up to {} B, worst input used {:.1} % of its allocation bound",
            r.name,
            r.about,
            r.wall.as_secs_f64(),
            r.max_len,
            r.worst_share * 100.0
        );
    }
    println!(
        "total {:.1} s on {jobs} thread(s), seed {}",
        t0.elapsed().as_secs_f64(),
        settings.seed
    );
    let mut clean = true;
    for r in reports.iter().filter(|r| !r.clean() || settings.only.is_some()) {
        clean &= r.clean();
        print!("{}", runner::findings(r, settings.seed));
    }
    if !clean {
        std::process::exit(1);
    }
}
