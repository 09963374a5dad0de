//! The generated code compiles where it is meant to: Rust as a `#![no_std]`,
//! `#![forbid(unsafe_code)]`, `#![deny(warnings, missing_docs)]` library with no dependencies
//! (rustc, as the tests run it), and the C header under `-std=c99 -Wall -Wextra -Werror -pedantic`,
//! where it must also agree with the interpreter bit for bit on every threshold neighbour.
//! (The 10^6-input equivalence of the Rust code is `tests/tests/codegen.rs` in dtpo-tests.)

mod common;

use common::{data, fixture, generate_data, options};
use dtpo_codegen::{Emit, Options, Precision, generate_file};
use dtpo_core::format::{ReadOptions, TreeActions, read_tree_json};
use dtpo_core::tree::{Leaf, Node};
use std::io::Write as _;
use std::process::{Command, Stdio};

#[test]
fn rust_output_builds_in_a_no_std_crate() {
    let dir = tempfile::tempdir().unwrap();
    let (fixture_name, fixture_bytes) = fixture();
    let both = options(Some(Precision::Both), Emit::Rust);
    let modules = [
        ("small", generate_data("small.tree.json", &options(None, Emit::Rust))),
        (
            "small_clamped",
            generate_data(
                "small.tree.json",
                &Options {
                    clamp: true,
                    fn_name: "policy".to_owned(),
                    ..both.clone()
                },
            ),
        ),
        (
            "fixed",
            generate_data("small-fixed.tree.json", &options(None, Emit::Rust)),
        ),
        (
            "fixed_only",
            generate_data("small-fixed.tree.json", &options(Some(Precision::Fixed), Emit::Rust)),
        ),
        ("discrete", generate_data("small-discrete.tree.json", &both)),
        (
            "reference",
            generate_file(&fixture_name, &fixture_bytes, &both).unwrap(),
        ),
    ];
    let mut lib = String::from(
        "#![no_std]\n#![forbid(unsafe_code)]\n#![deny(warnings, missing_docs)]\n//! Generated policies.\n",
    );
    for (name, code) in &modules {
        std::fs::write(dir.path().join(format!("{name}.rs")), code).unwrap();
        lib.push_str(&format!(
            "/// `{name}`.\npub mod {name} {{\n    include!(\"{name}.rs\");\n}}\n"
        ));
    }
    std::fs::write(dir.path().join("lib.rs"), lib).unwrap();
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_owned());
    let out = Command::new(rustc)
        .args(["--edition", "2024", "--crate-type", "lib", "--emit", "metadata", "-o"])
        .arg(dir.path().join("libpolicies.rmeta"))
        .arg(dir.path().join("lib.rs"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The C driver: reads lines of hex f32 bits, prints the output bits.
const DRIVER: &str = r#"
#include <stdio.h>
#include <string.h>
#include "policy.h"
int main(void) {
    unsigned int bits[ACT_OBS_DIM];
    for (;;) {
        float obs[ACT_OBS_DIM], out[ACT_ACT_DIM];
        for (int i = 0; i < ACT_OBS_DIM; i++) {
            if (scanf("%x", &bits[i]) != 1) return 0;
            memcpy(&obs[i], &bits[i], 4);
        }
        act(obs, out);
        for (int d = 0; d < ACT_ACT_DIM; d++) {
            unsigned int o;
            memcpy(&o, &out[d], 4);
            printf("%08x ", o);
        }
        printf("\n");
    }
}
"#;

fn next_up(x: f32) -> f32 {
    if x == 0.0 {
        f32::from_bits(1)
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() + 1)
    } else {
        f32::from_bits(x.to_bits() - 1)
    }
}

#[test]
fn c_output_compiles_and_matches_the_interpreter() {
    let Ok(cc) = Command::new("cc").arg("--version").output() else {
        eprintln!("no C compiler (cc) here: skipped");
        return;
    };
    assert!(cc.status.success());
    let (fixture_name, fixture_bytes) = fixture();
    let trees = [
        ("small.tree.json".to_owned(), data("small.tree.json")),
        ("small-discrete.tree.json".to_owned(), data("small-discrete.tree.json")),
        (fixture_name, fixture_bytes),
    ];
    for (name, bytes) in trees {
        let dir = tempfile::tempdir().unwrap();
        let code = generate_file(&name, &bytes, &options(Some(Precision::Both), Emit::C)).unwrap();
        std::fs::write(dir.path().join("policy.h"), code).unwrap();
        std::fs::write(dir.path().join("main.c"), DRIVER).unwrap();
        let exe = dir.path().join("driver");
        let out = Command::new("cc")
            .args(["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o"])
            .arg(&exe)
            .arg(dir.path().join("main.c"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));

        let doc = read_tree_json(&bytes, ReadOptions::default()).unwrap();
        let dim = doc.features.len();
        let mut inputs: Vec<Vec<f32>> = Vec::new();
        let specials = [0.0f32, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 100.0, -100.0];
        for node in doc.tree.nodes() {
            if let Node::Split { feature, threshold, .. } = *node {
                for v in [threshold, next_up(threshold), -next_up(-threshold)]
                    .into_iter()
                    .chain(specials)
                {
                    for base in [0.0f32, 0.5, -0.5, 5.0] {
                        let mut obs = vec![base; dim];
                        obs[feature as usize] = v;
                        inputs.push(obs);
                    }
                }
            }
        }
        let text: String = inputs
            .iter()
            .map(|o| o.iter().map(|x| format!("{:08x} ", x.to_bits())).collect::<String>() + "\n")
            .collect();
        let mut child = Command::new(&exe)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        child.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
        let out = child.wait_with_output().unwrap();
        let lines: Vec<&str> = std::str::from_utf8(&out.stdout).unwrap().lines().collect();
        assert_eq!(lines.len(), inputs.len(), "{name}");
        for (obs, line) in inputs.iter().zip(lines) {
            let tree = &doc.tree;
            let expected: Vec<f32> = match (tree.leaf(obs).unwrap(), &doc.action) {
                (Leaf::Continuous { mean, .. }, _) => mean.to_vec(),
                (Leaf::Discrete { action, .. }, TreeActions::Discrete { values }) => values[action].clone(),
                _ => unreachable!(),
            };
            let want: String = expected.iter().map(|x| format!("{:08x} ", x.to_bits())).collect();
            assert_eq!(line, want.as_str(), "{name}: obs {obs:?}");
        }
    }
}
