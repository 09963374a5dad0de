//! One DTPO-c iteration replayed on batches recorded from the reference implementation
//! (`tests/fixtures/reference/`, see its README): GAE, advantage normalization, the surrogate,
//! its clipped gradient, the targets, the tree fit, the acceptance test and the critic's
//! clipped-value Adam updates must agree with the reference's jax/scikit-learn arithmetic.

use dtpo_train::algo::surrogate::{
    clip_global_norm, continuous_surrogate, continuous_targets, discrete_leaf, discrete_surrogate, discrete_targets,
    gaussian_logp, softmax,
};
use dtpo_train::learn::cart::{CartNode, CartParams, RegressionTree, fit_regression_tree};
use dtpo_train::learn::gae;
use dtpo_train::learn::mlp::Mlp;
use dtpo_train::learn::mlp::adam::{Adam, AdamVariant, OPTAX_EPS};
use dtpo_train::learn::mlp::value::ValueFunction;
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/reference/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn f32s(v: &Value) -> Vec<f32> {
    f64s(v).into_iter().map(|x| x as f32).collect()
}

/// f32 quantities are stored as their shortest decimal; widen the f32 they denote.
fn f32s_wide(v: &Value) -> Vec<f64> {
    f32s(v).into_iter().map(f64::from).collect()
}

fn ints(v: &Value) -> Vec<i64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_i64().expect("integer"))
        .collect()
}

/// Largest `|a − b| / max(1, |b|)`.
fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

/// The reference's flat tree arrays evaluated as the reference does: from node 0, while the two
/// child ids differ, go left iff `x[feature] <= threshold` (thresholds are f32 there).
struct FlatTree {
    features: Vec<i64>,
    thresholds: Vec<f32>,
    left: Vec<i64>,
    right: Vec<i64>,
    leaf_params: Vec<f32>,
}

impl FlatTree {
    fn from_json(t: &Value) -> Self {
        FlatTree {
            features: ints(&t["features"]),
            thresholds: f32s(&t["thresholds"]),
            left: ints(&t["children_left"]),
            right: ints(&t["children_right"]),
            leaf_params: f32s(&t["leaf_params"]),
        }
    }

    /// `[μ, log σ]` of the leaf `row` reaches.
    fn output(&self, row: &[f32]) -> [f64; 2] {
        let mut k = 0usize;
        while self.left[k] != self.right[k] {
            let f = self.features[k] as usize;
            k = if row[f] <= self.thresholds[k] {
                self.left[k]
            } else {
                self.right[k]
            } as usize;
        }
        [
            f64::from(self.leaf_params[2 * k]),
            f64::from(self.leaf_params[2 * k + 1]),
        ]
    }
}

/// Asserts that `reg` has sklearn's recorded structure `fitted` (node order, features, `f64`
/// thresholds, children) and calls `leaf(node, value)` for every leaf.
fn assert_same_tree(reg: &RegressionTree, fitted: &Value, label: &str, mut leaf: impl FnMut(usize, &[f64])) {
    let (features, left, right) = (
        ints(&fitted["features"]),
        ints(&fitted["children_left"]),
        ints(&fitted["children_right"]),
    );
    let thresholds = f64s(&fitted["thresholds"]);
    assert_eq!(reg.nodes.len(), features.len(), "{label}: node count");
    for (i, node) in reg.nodes.iter().enumerate() {
        match node {
            CartNode::Split {
                feature,
                threshold_f64,
                left: l,
                right: r,
                ..
            } => {
                assert_eq!(*feature as i64, features[i], "{label}, node {i}: feature");
                assert_eq!(*threshold_f64, thresholds[i], "{label}, node {i}: threshold");
                assert_eq!(
                    (*l as i64, *r as i64),
                    (left[i], right[i]),
                    "{label}, node {i}: children"
                );
            }
            CartNode::Leaf { value, .. } => {
                assert_eq!(
                    (left[i], right[i]),
                    (-1, -1),
                    "{label}, node {i}: the reference splits here"
                );
                leaf(i, value);
            }
        }
    }
}

struct Case {
    v: Value,
    n: usize,
    obs: Vec<f32>,
}

impl Case {
    fn load(name: &str) -> Self {
        let v = load(name);
        let n = v["n"].as_u64().expect("n") as usize;
        let obs = f32s(&v["obs"]);
        assert_eq!(obs.len(), 3 * n);
        Case { v, n, obs }
    }

    fn expected(&self, key: &str) -> &Value {
        &self.v["expected"][key]
    }
}

/// GAE (batch end bootstrapped by 0, dones cut the trace) and normalization.
fn check_advantages(case: &Case) {
    let rewards = f32s_wide(&case.v["rewards"]);
    let values = f32s_wide(&case.v["v_old"]);
    let dones: Vec<bool> = ints(&case.v["done"]).iter().map(|&d| d != 0).collect();
    let mut adv = gae::advantages(&rewards, &values, &dones, &[0.0], 1, 0.99, 0.95);
    let want = f32s_wide(case.expected("raw_advantages"));
    // The reference accumulates in f32: about 1e-7 relative per step of the trace.
    let d = max_rel_diff(&adv, &want);
    assert!(d < 2e-5, "GAE differs from the reference by {d:e} (relative)");
    gae::normalize(&mut adv);
    let d = max_rel_diff(&adv, &f32s_wide(case.expected("advantages")));
    assert!(d < 2e-5, "normalized advantages differ from the reference by {d:e}");
}

/// One tree update from the reference's own (f32) advantages; returns the fitted leaf count.
fn check_tree_update(case: &Case) -> usize {
    let n = case.n;
    let actions = f32s(&case.v["actions"]);
    let adv = f32s_wide(case.expected("advantages"));
    let old = FlatTree::from_json(&case.v["tree"]);
    let z_old: Vec<f64> = case.obs.chunks_exact(3).flat_map(|row| old.output(row)).collect();
    let prev_logp: Vec<f64> = (0..n)
        .map(|i| gaussian_logp(f64::from(actions[i]), z_old[2 * i], z_old[2 * i + 1]))
        .collect();

    // At the old tree every ratio is 1, so the surrogate is Σ A ≈ 0 (f32 noise in the reference).
    let before = continuous_surrogate(&z_old, &actions, &prev_logp, &adv, 0.2, None);
    let want_before = case.expected("surrogate_before").as_f64().unwrap();
    assert!(
        (before - want_before).abs() < 1e-3,
        "surrogate before: {before} vs {want_before}"
    );

    let mut grad = vec![0.0; 2 * n];
    continuous_surrogate(&z_old, &actions, &prev_logp, &adv, 0.2, Some(&mut grad));
    let norm = clip_global_norm(&mut grad, 100.0);
    let want_norm = case.expected("grad_norm").as_f64().unwrap();
    assert!(
        (norm / want_norm - 1.0).abs() < 1e-5,
        "gradient norm {norm} vs {want_norm}"
    );
    let targets = continuous_targets(&z_old, &grad, 1.0, &[-2.0], &[2.0]);
    let d = max_rel_diff(&targets, &f32s_wide(case.expected("targets")));
    assert!(d < 1e-5, "targets differ from the reference by {d:e}");

    // The fit on the reference's (f32) targets must pick the reference's splits, in the same
    // order. (Ours are f64, about 1e-7 relative away, which can flip a near-tie deep in the tree.)
    let params = CartParams {
        max_leaf_nodes: Some(32),
        random_state: case.expected("random_state").as_u64().unwrap() as u32,
        ..CartParams::default()
    };
    let ref_targets = f32s_wide(case.expected("targets"));
    let reg = fit_regression_tree(&case.obs, 3, &ref_targets, 2, &params).expect("fit");
    let mu = f32s(&case.expected("fitted")["mu"]);
    assert_same_tree(&reg, case.expected("fitted"), "DTPO-c", |i, value| {
        assert!(
            (value[0] as f32 - mu[i]).abs() <= 1e-6,
            "node {i}: leaf μ {} vs {}",
            value[0],
            mu[i]
        );
    });

    // The candidate's surrogate with σ from the schedule: 1 before the decay, 0.4 during it.
    for (sigma, key) in [(1.0f64, "1.0"), (0.4, "0.4")] {
        let log_sigma = f64::from((sigma as f32).ln());
        let z_new: Vec<f64> = case
            .obs
            .chunks_exact(3)
            .flat_map(|row| [f64::from((reg.predict(row)[0] as f32).clamp(-2.0, 2.0)), log_sigma])
            .collect();
        let after = continuous_surrogate(&z_new, &actions, &prev_logp, &adv, 0.2, None);
        let want = case.expected("surrogate_after")[key].as_f64().unwrap();
        assert!(
            (after - want).abs() <= 1e-4 * want.abs().max(1.0),
            "σ = {sigma}: surrogate after {after} vs {want}"
        );
        assert_eq!(after >= before, want >= want_before, "σ = {sigma}: acceptance decision");
        // The whole update on our own arithmetic (targets included) lands on the same value.
        let ours = fit_regression_tree(&case.obs, 3, &targets, 2, &params).expect("fit");
        let z_ours: Vec<f64> = case
            .obs
            .chunks_exact(3)
            .flat_map(|row| [f64::from((ours.predict(row)[0] as f32).clamp(-2.0, 2.0)), log_sigma])
            .collect();
        let after_ours = continuous_surrogate(&z_ours, &actions, &prev_logp, &adv, 0.2, None);
        assert!(
            (after_ours - want).abs() <= 1e-4 * want.abs().max(1.0),
            "σ = {sigma}: surrogate after the fit on our own targets {after_ours} vs {want}"
        );
    }
    reg.n_leaves()
}

#[test]
fn tree_update_matches_the_reference_from_the_initial_leaf() {
    let case = Case::load("seed1-iteration0.json");
    check_advantages(&case);
    assert_eq!(check_tree_update(&case), 32);
}

#[test]
fn tree_update_matches_the_reference_from_a_fitted_tree() {
    let case = Case::load("seed1-iteration3.json");
    check_advantages(&case);
    assert_eq!(check_tree_update(&case), 32);
}

#[test]
fn critic_update_matches_the_reference() {
    let case = Case::load("seed1-iteration0.json");
    let critic = &case.v["critic"];
    let before = f32s(&critic["params_before"]);
    let sizes = [3usize, 64, 64, 1];
    let mut net = Mlp::zeros(&sizes);
    let mut at = 0;
    for l in 0..3 {
        let (w, b) = (sizes[l] * sizes[l + 1], sizes[l + 1]);
        net.kernel_mut(l).copy_from_slice(&before[at..at + w]);
        net.bias_mut(l).copy_from_slice(&before[at + w..at + w + b]);
        at += w + b;
    }
    assert_eq!(at, before.len());
    let adam = Adam::new(net.num_params(), 2.5e-4, OPTAX_EPS, AdamVariant::Optax);
    let mut critic_fn = ValueFunction::from_parts(net, adam);

    // The reference's targets: R = A + V_old in f32.
    let v_old = f32s(&case.v["v_old"]);
    let raw = f32s(case.expected("raw_advantages"));
    let returns: Vec<f32> = raw.iter().zip(&v_old).map(|(a, v)| a + v).collect();
    let mut pred = vec![0.0f32; case.n];
    critic_fn.predict(&case.obs, &mut pred);
    let d0 = pred
        .iter()
        .zip(&v_old)
        .map(|(p, v)| (p - v).abs())
        .fold(0.0f32, f32::max);
    assert!(d0 < 1e-5, "V_old recomputed differs by {d0}");

    let orders: Vec<Vec<usize>> = critic["orders"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| ints(o).into_iter().map(|i| i as usize).collect())
        .collect();
    critic_fn.update_clipped_in_orders(&case.obs, &returns, &v_old, Some(0.2), &orders, 64);
    critic_fn.predict(&case.obs, &mut pred);
    let want = f32s(&critic["predictions_after"]);
    let moved = want
        .iter()
        .zip(&v_old)
        .map(|(w, v)| (w - v).abs())
        .fold(0.0f32, f32::max);
    let diff = pred
        .iter()
        .zip(&want)
        .map(|(p, w)| (p - w).abs())
        .fold(0.0f32, f32::max);
    assert!(moved > 1e-2, "the recorded update barely moved the critic ({moved})");
    assert!(
        diff < 1e-3 * moved,
        "critic after the update differs by {diff} (it moved by {moved})"
    );
}

/// A fitted discrete tree as the trainer keeps it: each leaf's probabilities from
/// [`discrete_leaf`], whose logarithms are the logits the surrogate sees.
struct DiscreteTree {
    reg: RegressionTree,
}

impl DiscreteTree {
    fn logits(&self, row: &[f32]) -> Vec<f64> {
        discrete_leaf(self.reg.predict(row))
            .iter()
            .map(|p| f64::from(*p).ln())
            .collect()
    }
}

/// Softmax of each row of `z` (`n × k`).
fn softmax_rows(z: &[f64], k: usize) -> Vec<f64> {
    let mut out = vec![0.0; z.len()];
    for (o, r) in out.chunks_exact_mut(k).zip(z.chunks_exact(k)) {
        softmax(r, o);
    }
    out
}

#[test]
fn discrete_updates_match_the_reference() {
    let case = Case::load("seed1-iteration0.json");
    let d = load("discrete-k5.json");
    let k = d["k"].as_u64().unwrap() as usize;
    let n = case.n;
    let adv = f32s_wide(case.expected("advantages"));
    // Update A starts from the uniform single leaf; update B from the tree A fitted.
    let mut z = vec![0.0; n * k];
    for (u, rec) in d["updates"].as_array().unwrap().iter().enumerate() {
        let actions: Vec<f32> = ints(&rec["actions"]).iter().map(|&a| a as f32).collect();
        let prev = softmax_rows(&z, k);
        let before = discrete_surrogate(&z, k, &actions, &prev, &adv, 0.2, None);
        let want_before = rec["surrogate_before"].as_f64().unwrap();
        assert!(
            (before - want_before).abs() < 1e-3,
            "update {u}: surrogate before {before} vs {want_before}"
        );
        let mut grad = vec![0.0; n * k];
        discrete_surrogate(&z, k, &actions, &prev, &adv, 0.2, Some(&mut grad));
        let targets = discrete_targets(&z, &grad, 1.0, k);
        let want_targets = f32s_wide(&rec["targets"]);
        let dt = max_rel_diff(&targets, &want_targets);
        assert!(dt < 1e-5, "update {u}: probability targets differ by {dt:e}");

        let params = CartParams {
            max_leaf_nodes: Some(d["max_leaf_nodes"].as_u64().unwrap() as usize),
            random_state: rec["random_state"].as_u64().unwrap() as u32,
            ..CartParams::default()
        };
        let reg = fit_regression_tree(&case.obs, 3, &want_targets, k, &params).expect("fit");
        let want_logits = f32s_wide(&rec["fitted"]["leaf_logits"]);
        assert_same_tree(&reg, &rec["fitted"], &format!("update {u}"), |i, value| {
            // Our leaf (probabilities) and the reference's logits ln(p + 1e-6) define the same
            // policy.
            let ours: Vec<f64> = discrete_leaf(value).iter().map(|p| f64::from(*p)).collect();
            let mut theirs = vec![0.0; k];
            softmax(&want_logits[i * k..(i + 1) * k], &mut theirs);
            let dp = max_rel_diff(&ours, &theirs);
            assert!(dp < 1e-5, "update {u}, node {i}: leaf policy differs by {dp:e}");
        });
        // The candidate's surrogate, and the whole update on our own targets.
        for (label, y) in [("reference targets", &want_targets), ("our targets", &targets)] {
            let tree = DiscreteTree {
                reg: fit_regression_tree(&case.obs, 3, y, k, &params).expect("fit"),
            };
            let z_new: Vec<f64> = case.obs.chunks_exact(3).flat_map(|row| tree.logits(row)).collect();
            let after = discrete_surrogate(&z_new, k, &actions, &prev, &adv, 0.2, None);
            let want = rec["surrogate_after"].as_f64().unwrap();
            assert!(
                (after - want).abs() <= 1e-4 * want.abs().max(1.0),
                "update {u}, {label}: surrogate after {after} vs {want}"
            );
            assert_eq!(after >= before, want >= want_before, "update {u}: acceptance decision");
        }
        // The next update starts from this one's tree, as the trainer keeps it.
        let tree = DiscreteTree { reg };
        z = case.obs.chunks_exact(3).flat_map(|row| tree.logits(row)).collect();
    }
}
