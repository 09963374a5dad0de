//! The x86 emulated control loop: the freestanding firmware, built for real, flies dtpo-core's
//! Pendulum through its byte stream, and every episode's return must equal `dtpo-train eval`'s
//! bit for bit. `DTPO_FLY_EPISODES` sets the episode count (default 20; the README's long run
//! uses 1 000).

use crate::util::workspace_root;
use dtpo_train::artifacts::read_policy;
use dtpo_train::dtpo::final_start_states;
use dtpo_train::hil::{Noise, fly};
use dtpo_train::rollout::evaluate;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const TREE: &str = "firmware-example/tree.json";
const POLICY: &str = "firmware-example/src/policy.rs";

fn episodes() -> usize {
    std::env::var("DTPO_FLY_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}

/// Builds the firmware with or without `fixed-policy`, each in its own target dir (so the two
/// builds never overwrite each other's binary, and the outer cargo's lock is not needed).
fn firmware(fixed: bool) -> &'static Path {
    static F32: OnceLock<PathBuf> = OnceLock::new();
    static FIXED: OnceLock<PathBuf> = OnceLock::new();
    let cell = if fixed { &FIXED } else { &F32 };
    cell.get_or_init(|| {
        let root = workspace_root();
        let target = root.join("target").join(if fixed { "loop-fixed" } else { "loop-f32" });
        let features = if fixed {
            "freestanding,fixed-policy"
        } else {
            "freestanding"
        };
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .current_dir(&root)
            .args([
                "build",
                "-q",
                "-p",
                "firmware-example",
                "--profile",
                "firmware",
                "--features",
                features,
            ])
            .arg("--target-dir")
            .arg(&target)
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the firmware ({features}) failed");
        target.join("firmware").join("firmware")
    })
}

fn tree_path() -> PathBuf {
    workspace_root().join(TREE)
}

#[test]
fn checked_in_policy_is_what_the_generator_makes_today() {
    let bytes = std::fs::read(tree_path()).unwrap();
    let options = dtpo_codegen::Options {
        output: Some(POLICY.into()),
        ..Default::default()
    };
    let fresh = dtpo_codegen::generate_file(TREE, &bytes, &options).unwrap();
    let checked_in = std::fs::read_to_string(workspace_root().join(POLICY)).unwrap();
    assert!(
        fresh == checked_in,
        "{POLICY} is stale: regenerate it with `cargo run -p dtpo-codegen -- {TREE} -o {POLICY}` from the workspace root"
    );
}

#[test]
fn firmware_links_neither_std_nor_libc() {
    for fixed in [false, true] {
        let bin = firmware(fixed);
        let elf = std::fs::read(bin).unwrap();
        assert_eq!(&elf[..4], b"\x7fELF");
        // Program headers: no PT_INTERP (3), no PT_DYNAMIC (2): a static binary with no loader.
        let phoff = u64::from_le_bytes(elf[0x20..0x28].try_into().unwrap()) as usize;
        let phentsize = u16::from_le_bytes(elf[0x36..0x38].try_into().unwrap()) as usize;
        let phnum = u16::from_le_bytes(elf[0x38..0x3a].try_into().unwrap()) as usize;
        for i in 0..phnum {
            let p_type = u32::from_le_bytes(elf[phoff + i * phentsize..][..4].try_into().unwrap());
            assert!(
                p_type != 2 && p_type != 3,
                "{}: has a dynamic segment or an interpreter",
                bin.display()
            );
        }
        let nm = Command::new("nm")
            .arg(bin)
            .output()
            .expect("nm (binutils) is installed");
        let symbols = String::from_utf8_lossy(&nm.stdout);
        for libc in [
            "__libc_start_main",
            "malloc",
            "printf",
            "GLIBC",
            "_IO_",
            "pthread",
            "std::",
        ] {
            assert!(!symbols.contains(libc), "{}: links {libc}", bin.display());
        }
        assert!(symbols.contains("_start"));
    }
}

fn check_flight(fixed: bool) {
    let (policy, encoding, doc) = read_policy(&tree_path()).unwrap();
    // The start states of the tree's recorded final evaluation (its first `episodes()` of them).
    let seed = doc.training["final_evaluation"]["seed"].as_u64().unwrap();
    let starts = final_start_states(seed, episodes());
    let expected = evaluate(&policy, encoding, &starts, 0.99);
    let report = fly(firmware(fixed), &starts, None).unwrap();
    assert_eq!(report.returns.len(), starts.len());
    for (i, (a, b)) in expected.returns.iter().zip(&report.returns).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "episode {i}: firmware {b} vs eval {a}");
    }
    assert_eq!(
        (report.safe_answers, report.firmware_errors, report.missed_good_frames),
        (0, 0, 0)
    );
    // With 1 000 episodes (the long run), the mean is exactly the one tree.json records.
    let recorded = &doc.training["final_evaluation"];
    if starts.len() == recorded["episodes"].as_u64().unwrap() as usize {
        assert_eq!(expected.mean_return(), recorded["mean_return"].as_f64().unwrap());
    }
}

#[test]
fn f32_firmware_flies_exactly_like_eval() {
    check_flight(false);
}

#[test]
fn fixed_point_firmware_flies_exactly_like_eval() {
    check_flight(true);
}

/// The mean recorded in tree.json is what `eval` computes from the same start states.
#[test]
fn recorded_final_return_is_reproduced_by_eval() {
    let (policy, encoding, doc) = read_policy(&tree_path()).unwrap();
    let recorded = &doc.training["final_evaluation"];
    let n = recorded["episodes"].as_u64().unwrap() as usize;
    let seed = recorded["seed"].as_u64().unwrap();
    let eval = evaluate(&policy, encoding, &final_start_states(seed, n), 0.99);
    assert_eq!(eval.mean_return(), recorded["mean_return"].as_f64().unwrap());
}

#[test]
fn corrupted_frames_get_the_safe_action_and_control_resumes() {
    for fixed in [false, true] {
        let starts = final_start_states(3, 5);
        let report = fly(firmware(fixed), &starts, Some(Noise { rate: 0.1, seed: 11 })).unwrap();
        assert!(
            report.corrupted > 50,
            "too little noise to mean anything: {}",
            report.corrupted
        );
        // every corrupted chunk answered with the safe action, counted by the firmware
        assert!(report.safe_answers >= report.corrupted);
        assert_eq!(u64::from(report.firmware_errors), report.safe_answers);
        // and every intact frame after a corruption answered normally
        assert_eq!(report.missed_good_frames, 0);
        assert_eq!(report.steps, 5 * 200);
    }
}
