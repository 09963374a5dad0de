//! The arm's freestanding firmware (`src/bin/firmware.rs`), built for real, flown in the
//! emulated control loop through its byte stream (6 measurements in, 2 torques out): every
//! episode's return equals `rollout::evaluate`'s of the checked-in tree, bit for bit.

use dtpo_core::format::{ReadOptions, TreeActions, read_tree_json};
use dtpo_tests::firmware::build_firmware;
use dtpo_tests::firmware_test;
use dtpo_train::sim::hil::{Noise, fly};
use dtpo_train::sim::plant::{EnvPlant, Plant};
use dtpo_train::sim::policy::Policy;
use dtpo_train::sim::rollout;
use dtpo_train::sim::rollout::final_start_states;
use planar_arm_example::arm::PlanarArm;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Builds the arm's firmware once, in a target dir of its own (so that the outer cargo's lock
/// is not needed), as `.ci/run` builds it.
fn firmware() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let target = workspace_root().join("target/loop-planar-arm");
        let args = [
            "-p",
            "planar-arm-example",
            "--no-default-features",
            "--features",
            "freestanding",
            "--profile",
            "firmware",
        ];
        build_firmware(&workspace_root(), &args, &target, None, "the arm's firmware");
        target.join("firmware/planar-arm-firmware")
    })
}

fn tree() -> Policy {
    let doc = read_tree_json(include_bytes!("../tree.json"), ReadOptions { strict: true }).unwrap();
    let TreeActions::Continuous { low, high } = doc.action else {
        panic!("a discrete tree")
    };
    Policy::Continuous {
        tree: doc.tree,
        low,
        high,
    }
}

fn episodes() -> usize {
    std::env::var("DTPO_FLY_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}

firmware_test! {
    fn the_arm_firmware_flies_exactly_like_eval() {
        let plant = EnvPlant::new(PlanarArm::default());
        assert_eq!((plant.measurement_dim(), plant.obs_dim(), plant.action_space().dim()), (6, 8, 2));
        let starts = final_start_states(&plant, 1, episodes());
        let expected = rollout::evaluate(&plant, &tree(), None, &starts, 0.99);
        let report = fly(firmware(), &plant, &starts, None).unwrap();
        assert_eq!(report.returns.len(), starts.len());
        for (i, (a, b)) in expected.returns.iter().zip(&report.returns).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "episode {i}: firmware {b} vs eval {a}");
        }
        assert_eq!(
            (report.safe_answers, report.firmware_errors, report.missed_good_frames),
            (0, 0, 0)
        );
        assert_eq!(report.steps, 200 * starts.len() as u64);
        // the tree, not the safe action, flew: the README's −27 against −185 with zero torque
        assert!(expected.mean_return() > -60.0, "{}", expected.mean_return());
    }
}

firmware_test! {
    fn corrupted_arm_frames_get_the_safe_action_and_control_resumes() {
        let plant = EnvPlant::new(PlanarArm::default());
        let starts = final_start_states(&plant, 3, 5);
        let report = fly(firmware(), &plant, &starts, Some(Noise { rate: 0.1, seed: 11 })).unwrap();
        assert!(report.corrupted > 50, "too little noise: {}", report.corrupted);
        assert!(report.safe_answers >= report.corrupted);
        assert_eq!(u64::from(report.firmware_errors), report.safe_answers);
        assert_eq!(report.missed_good_frames, 0);
    }
}

firmware_test! {
    /// Pendulum's 2 measurements are not the arm's 6: the firmware refuses the frame (its size
    /// check), and the rig says so instead of flying on safe actions.
    fn the_arm_firmware_refuses_another_plants_frames() {
        let pendulum = EnvPlant::new(dtpo_core::env::Pendulum::default());
        let starts = final_start_states(&pendulum, 1, 1);
        let err = fly(firmware(), &pendulum, &starts, None).unwrap_err().to_string();
        assert!(err.contains("built for another plant?"), "{err}");
    }
}
