//! Nothing a file can contain makes the reader + generator panic: arbitrary bytes and mutated
//! valid trees give either code or a one-line error that starts with the file name.

mod common;

use common::data;
use dtpo_codegen::{Emit, Layout, ObsBounds, Options, Precision, generate_file};
use proptest::prelude::*;
use serde_json::Value;

fn check(bytes: &[u8], options: &Options) {
    match generate_file("t.json", bytes, options) {
        Ok(code) => {
            assert!(code.contains("pub const OBS_DIM") || code.contains("_OBS_DIM"));
            assert_eq!(
                generate_file("t.json", bytes, options).unwrap(),
                code,
                "not deterministic"
            );
        }
        Err(e) => {
            let message = e.to_string();
            assert!(message.starts_with("t.json: "), "{message}");
        }
    }
}

fn any_options() -> impl Strategy<Value = Options> {
    (
        prop_oneof![
            Just(None),
            Just(Some(Precision::F32)),
            Just(Some(Precision::Fixed)),
            Just(Some(Precision::Both))
        ],
        prop::option::of(0u8..=40),
        any::<bool>(),
        any::<bool>(),
        prop_oneof![Just("act"), Just("p"), Just("fn"), Just("Bad")],
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(precision, frac_bits, clamp, c, name, strict, trained)| Options {
            fn_name: name.to_owned(),
            precision,
            frac_bits,
            clamp,
            emit: if c { Emit::C } else { Emit::Rust },
            strict,
            layout: if trained { Layout::Trained } else { Layout::MinExpected },
            ..Options::default()
        })
}

/// A JSON value that may break a field.
fn any_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        (0u64..12).prop_map(Value::from),
        any::<f64>()
            .prop_filter("finite", |x| x.is_finite())
            .prop_map(Value::from),
        Just(Value::from(1e39)),
        Just(Value::from(-0.0)),
        "[a-z_]{0,6}".prop_map(Value::from),
        Just(serde_json::json!([])),
        Just(serde_json::json!([0.5, 0.5])),
        Just(serde_json::json!({"kind": "fixed", "frac_bits": 31})),
    ]
}

/// Sets, replaces or removes something somewhere in `doc`, chosen by `path`.
fn mutate(here: &mut Value, path: &[usize], value: Value, remove: bool) {
    let Some((&step, rest)) = path.split_first() else {
        *here = value;
        return;
    };
    match here {
        Value::Object(map) if !map.is_empty() => {
            let key = map.keys().nth(step % map.len()).unwrap().clone();
            if rest.is_empty() && remove {
                map.remove(&key);
            } else {
                mutate(map.get_mut(&key).unwrap(), rest, value, remove);
            }
        }
        Value::Array(items) if !items.is_empty() => {
            let i = step % items.len();
            if rest.is_empty() && remove {
                items.remove(i);
            } else {
                mutate(&mut items[i], rest, value, remove);
            }
        }
        _ => *here = value,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300), options in any_options()) {
        check(&bytes, &options);
    }

    #[test]
    fn mutated_trees_never_panic(
        file in 0usize..3,
        mutations in prop::collection::vec(
            (prop::collection::vec(0usize..16, 1..5), any_value(), any::<bool>()), 1..4),
        options in any_options(),
    ) {
        let name = ["small.tree.json", "small-fixed.tree.json", "small-discrete.tree.json"][file];
        let mut doc: Value = serde_json::from_slice(&data(name)).unwrap();
        for (path, value, remove) in mutations {
            mutate(&mut doc, &path, value, remove);
        }
        check(serde_json::to_string(&doc).unwrap().as_bytes(), &options);
    }

    #[test]
    fn truncated_trees_never_panic(cut in 0usize..2000, options in any_options()) {
        let bytes = data("small-discrete.tree.json");
        check(&bytes[..cut.min(bytes.len())], &options);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Every valid tree generates, in every precision and language, deterministically.
    #[test]
    fn random_valid_trees_always_generate(
        seed in any::<u64>(),
        leaves in 1usize..300,
        obs_dim in 1usize..5,
        act_dim in 1usize..3,
        discrete in prop::option::of(1usize..5),
        frac_bits in prop::option::of(0u8..=31),
        distinct in 1usize..6,
        bounded in any::<bool>(),
        options in any_options(),
    ) {
        let spec = dtpo_codegen::synth::RandomTree {
            seed,
            leaves,
            obs_dim,
            act_dim,
            discrete,
            fixed: frac_bits.and_then(dtpo_core::fixed::FixedPoint::new),
            range: 8.0,
            distinct_outputs: distinct,
            samples: seed % 2 == 0,
        };
        let json = dtpo_codegen::synth::random_tree(&spec).to_json();
        // With an observation box, small trees get the min-expected search, larger ones its limits.
        let obs_bounds = bounded.then(|| ObsBounds::new(vec![(-6.0, 6.0); obs_dim]).unwrap());
        let options = Options { fn_name: "act".to_owned(), frac_bits: None, obs_bounds, ..options };
        let code = generate_file("t.json", json.as_bytes(), &options);
        prop_assert!(code.is_ok(), "{:?}", code.err());
        prop_assert_eq!(code.ok(), generate_file("t.json", json.as_bytes(), &options).ok());
    }
}
