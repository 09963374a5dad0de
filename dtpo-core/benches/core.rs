//! Prints Pendulum steps per second and tree inference nanoseconds per call.
//!
//! `cargo bench -p dtpo-core --features alloc`. Uses the reference DTPO-c tree (32 leaves, depth
//! 10) from `tests/fixtures/trees`, and uniform random observations over the
//! observation box. Each figure is the best of 7 timed runs, to keep a shared machine's noise out.

use dtpo_core::env::{Env, Pendulum, PendulumState};
use dtpo_core::format::{ReadOptions, read_tree_json};
use rand_core::{Rng, SeedableRng};
use std::hint::black_box;
use std::time::Instant;

fn best_of<F: FnMut() -> u64>(runs: usize, mut f: F) -> (f64, u64) {
    let mut best = f64::INFINITY;
    let mut work = 0;
    for _ in 0..runs {
        let t = Instant::now();
        work = f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (best, work)
}

fn main() {
    // Pendulum: 1000 episodes of 200 steps with a cheap deterministic action pattern.
    let (secs, steps) = best_of(7, || {
        let mut env = Pendulum::default();
        let mut n = 0u64;
        for ep in 0..1000 {
            env.reset_to(PendulumState {
                theta: (ep as f64) * 0.00628 - core::f64::consts::PI,
                theta_dot: 0.0,
            });
            for t in 0..200 {
                let s = env.step(&[black_box(((t % 9) as f32) * 0.5 - 2.0)]);
                black_box(s.reward);
                n += 1;
            }
        }
        n
    });
    println!(
        "pendulum_step: {:.1} M steps/s ({:.1} ns/step)",
        steps as f64 / secs / 1e6,
        secs / steps as f64 * 1e9
    );

    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/trees/reference-dtpoc-seed1.tree.json");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc = read_tree_json(&bytes, ReadOptions::default()).expect("fixture is valid");
    let tree = doc.tree;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let mut uniform = |lo: f32, hi: f32| lo + (hi - lo) * ((rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32);
    let inputs: Vec<[f32; 3]> = (0..4096)
        .map(|_| [uniform(-1.0, 1.0), uniform(-1.0, 1.0), uniform(-8.0, 8.0)])
        .collect();
    let calls = 1_000_000u64;
    let (secs, _) = best_of(7, || {
        let mut acc = 0.0f32;
        for i in 0..calls as usize {
            let obs = black_box(&inputs[i & 4095]);
            acc += tree.mean(obs).map_or(0.0, |m| m[0]);
        }
        black_box(acc);
        calls
    });
    println!(
        "tree_inference ({} leaves, depth {}): {:.2} ns/call",
        tree.n_leaves(),
        tree.depth(),
        secs / calls as f64 * 1e9
    );
    let blob = dtpo_core::blob::encode_to_vec(&tree, None).expect("encodes");
    println!("postcard blob ({} leaves): {} bytes", tree.n_leaves(), blob.len());
}
