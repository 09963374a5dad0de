//! The x86 emulated control loop: the freestanding firmware, built for real, flies dtpo-core's
//! Pendulum through its byte stream, and every episode's return must equal `dtpo-train eval`'s
//! bit for bit. `DTPO_FLY_EPISODES` sets the episode count (default 20; the README's long run
//! uses 1 000).

use crate::util::{fixture_path, workspace_root};
use dtpo_core::env::Pendulum;
use dtpo_tests::firmware::build_firmware;
use dtpo_tests::firmware_test;
use dtpo_train::sim::hil::{Noise, fly};
use dtpo_train::sim::plant::EnvPlant;
use dtpo_train::sim::rollout::evaluate;
use dtpo_train::sim::rollout::final_start_states;
use dtpo_train::store::artifacts::{LoadedTree, read_policy};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

const TREE: &str = "firmware-example/tree.json";
const POLICY: &str = "firmware-example/src/policy.rs";
/// An `f32` Pendulum tree the project did not train (the reference implementation's seed 1).
const F32_TREE: &str = "trees/reference-dtpoc-seed1.tree.json";

fn episodes() -> usize {
    std::env::var("DTPO_FLY_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}

/// Which policy a firmware build flies, and how.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Build {
    /// The checked-in fixed-point tree through the `f32` `act` on quantized observations.
    CheckedInF32,
    /// The checked-in fixed-point tree through the integer-only `act_fixed`.
    CheckedInFixed,
    /// The reference `f32` tree (the trainer's default output: no `--obs-encoding`), compiled
    /// with the generator's defaults: only `act`, no `FRAC_BITS`.
    F32Tree,
    /// The same `f32` tree compiled with `--precision both`: it has `FRAC_BITS` and
    /// `act_fixed`, yet must still be fed raw `f32` observations.
    F32TreeBoth,
}

impl Build {
    fn name(self) -> &'static str {
        match self {
            Build::CheckedInF32 => "loop-f32",
            Build::CheckedInFixed => "loop-fixed",
            Build::F32Tree => "loop-f32-tree",
            Build::F32TreeBoth => "loop-f32-tree-both",
        }
    }

    fn tree(self) -> PathBuf {
        match self {
            Build::CheckedInF32 | Build::CheckedInFixed => workspace_root().join(TREE),
            Build::F32Tree | Build::F32TreeBoth => fixture_path(F32_TREE),
        }
    }

    /// The generated policy to build with, `None` for the checked-in `src/policy.rs`.
    fn policy(self, target: &Path) -> Option<PathBuf> {
        let precision = match self {
            Build::CheckedInF32 | Build::CheckedInFixed => return None,
            Build::F32Tree => None,
            Build::F32TreeBoth => Some(dtpo_codegen::Precision::Both),
        };
        let options = dtpo_codegen::Options {
            precision,
            ..Default::default()
        };
        let tree = self.tree();
        let code = dtpo_codegen::generate_file(F32_TREE, &std::fs::read(&tree).unwrap(), &options).unwrap();
        std::fs::create_dir_all(target).unwrap();
        let path = target.join("policy.rs");
        std::fs::write(&path, code).unwrap();
        Some(path)
    }
}

/// Builds the firmware for `build`, each in its own target dir (so that builds never overwrite
/// each other's binary, and the outer cargo's lock is not needed).
fn firmware(build: Build) -> PathBuf {
    static BUILT: Mutex<Vec<(Build, PathBuf)>> = Mutex::new(Vec::new());
    let mut built = BUILT.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, bin)) = built.iter().find(|(b, _)| *b == build) {
        return bin.clone();
    }
    let root = workspace_root();
    let target = root.join("target").join(build.name());
    let features = if build == Build::CheckedInFixed {
        "freestanding,fixed-policy"
    } else {
        "freestanding"
    };
    let policy = build.policy(&target);
    let args = [
        "-p",
        "firmware-example",
        "--profile",
        "firmware",
        "--features",
        features,
    ];
    let what = format!("the firmware ({build:?}, {features})");
    build_firmware(&root, &args, &target, policy.as_deref(), &what);
    let bin = target.join("firmware").join("firmware");
    built.push((build, bin.clone()));
    bin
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

firmware_test! {
    fn firmware_links_neither_std_nor_libc() {
        for build in [Build::CheckedInF32, Build::CheckedInFixed] {
            let bin = firmware(build);
            let elf = std::fs::read(&bin).unwrap();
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
            let nm = Command::new("nm").arg(&bin).output().expect("nm (binutils) is installed");
            let symbols = String::from_utf8_lossy(&nm.stdout);
            for libc in ["__libc_start_main", "malloc", "printf", "GLIBC", "_IO_", "pthread", "std::"] {
                assert!(!symbols.contains(libc), "{}: links {libc}", bin.display());
            }
            assert!(symbols.contains("_start"));
        }
    }
}

/// Flies `build`'s tree through its firmware and checks every return against `eval`.
fn check_flight(build: Build) {
    let LoadedTree {
        policy,
        encoding,
        plant,
        doc,
    } = read_policy(&build.tree()).unwrap();
    // The start states of the tree's recorded final evaluation (its first `episodes()` of them);
    // a tree made elsewhere records none, and flies on seed 1's.
    let recorded = doc.training.get("final_evaluation").cloned().unwrap_or_default();
    let starts = final_start_states(plant.as_ref(), recorded["seed"].as_u64().unwrap_or(1), episodes());
    let expected = evaluate(plant.as_ref(), &policy, encoding, &starts, 0.99);
    let report = fly(&firmware(build), plant.as_ref(), &starts, None).unwrap();
    assert_eq!(report.returns.len(), starts.len());
    for (i, (a, b)) in expected.returns.iter().zip(&report.returns).enumerate() {
        assert_eq!(
            a.to_bits(),
            b.to_bits(),
            "{build:?}, episode {i}: firmware {b} vs eval {a}"
        );
    }
    assert_eq!(
        (report.safe_answers, report.firmware_errors, report.missed_good_frames),
        (0, 0, 0)
    );
    // With 1 000 episodes (the long run), the mean is exactly the one tree.json records.
    if recorded["episodes"].as_u64() == Some(starts.len() as u64) {
        assert_eq!(expected.mean_return(), recorded["mean_return"].as_f64().unwrap());
    }
}

firmware_test! {
    fn f32_firmware_flies_exactly_like_eval() {
        check_flight(Build::CheckedInF32);
    }
}

firmware_test! {
    fn fixed_point_firmware_flies_exactly_like_eval() {
        check_flight(Build::CheckedInFixed);
    }
}

firmware_test! {
    /// A tree trained on raw `f32` observations is flown on raw observations, whether its code
    /// has only `act` or also the fixed-point parts (`--precision both`).
    fn firmware_flies_an_f32_tree_exactly_like_eval() {
        check_flight(Build::F32Tree);
        check_flight(Build::F32TreeBoth);
    }
}

/// The mean recorded in tree.json is what `eval` computes from the same start states.
#[test]
fn recorded_final_return_is_reproduced_by_eval() {
    let LoadedTree {
        policy,
        encoding,
        plant,
        doc,
    } = read_policy(&tree_path()).unwrap();
    let recorded = &doc.training["final_evaluation"];
    let n = recorded["episodes"].as_u64().unwrap() as usize;
    let seed = recorded["seed"].as_u64().unwrap();
    let starts = final_start_states(plant.as_ref(), seed, n);
    let eval = evaluate(plant.as_ref(), &policy, encoding, &starts, 0.99);
    assert_eq!(eval.mean_return(), recorded["mean_return"].as_f64().unwrap());
}

firmware_test! {
    fn corrupted_frames_get_the_safe_action_and_control_resumes() {
        for build in [Build::CheckedInF32, Build::CheckedInFixed] {
            let plant = EnvPlant::new(Pendulum::default());
            let starts = final_start_states(&plant, 3, 5);
            let report = fly(&firmware(build), &plant, &starts, Some(Noise { rate: 0.1, seed: 11 })).unwrap();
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
}
