//! The binary: output, atomic `-o`, and exit code 2 with a one-line message naming the file for
//! every failure, leaving no output file behind.

mod common;

use common::data;
use std::path::Path;
use std::process::{Command, Output};

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dtpo-codegen"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The directory holds exactly these file names.
fn assert_files(dir: &Path, expected: &[&str]) {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, expected);
}

fn failure(out: &Output, starts_with: &str) {
    assert_eq!(out.status.code(), Some(2), "{}", stderr(out));
    assert!(out.stdout.is_empty());
    let message = stderr(out);
    assert_eq!(message.lines().count(), 1, "{message}");
    assert!(message.starts_with(starts_with), "{message}");
}

#[test]
fn stdout_and_output_file_hold_the_library_output() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tree.json"), data("small.tree.json")).unwrap();
    let out = run(dir.path(), &["tree.json", "--precision", "both"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let options = dtpo_codegen::Options {
        precision: Some(dtpo_codegen::Precision::Both),
        ..Default::default()
    };
    let expected = dtpo_codegen::generate_file("tree.json", &data("small.tree.json"), &options).unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), expected);

    // The layout options reach the library (and the regenerate command), negative bounds included.
    let out = run(
        dir.path(),
        &["tree.json", "--layout", "trained", "--obs-bounds", "-1:1,-1:1,-4:4"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let options = dtpo_codegen::Options {
        layout: dtpo_codegen::Layout::Trained,
        obs_bounds: Some(dtpo_codegen::ObsBounds::parse("-1:1,-1:1,-4:4").unwrap()),
        ..Default::default()
    };
    let expected = dtpo_codegen::generate_file("tree.json", &data("small.tree.json"), &options).unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), expected);
    assert!(
        expected.contains("dtpo-codegen tree.json --layout trained --obs-bounds -1.0:1.0,-1.0:1.0,-4.0:4.0\n"),
        "{expected}"
    );

    let out = run(dir.path(), &["tree.json", "-o", "policy.rs", "--emit", "c"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let written = std::fs::read_to_string(dir.path().join("policy.rs")).unwrap();
    assert!(written.contains("static inline void act("), "{written}");
    assert!(
        written.contains("dtpo-codegen tree.json --emit c -o policy.rs"),
        "{written}"
    );
    assert_files(dir.path(), &["policy.rs", "tree.json"]);
}

#[test]
fn every_failure_exits_2_names_the_file_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    failure(
        &run(p, &["missing.json", "-o", "out.rs"]),
        "dtpo-codegen: missing.json: cannot read: ",
    );

    let bad = String::from_utf8(data("small.tree.json"))
        .unwrap()
        .replace("\"left\": 3", "\"left\": 0");
    std::fs::write(p.join("bad.json"), bad).unwrap();
    failure(
        &run(p, &["bad.json", "-o", "out.rs"]),
        "dtpo-codegen: bad.json: node 1: field \"left\": child 0 is not after its parent",
    );

    std::fs::write(p.join("junk.json"), b"{ not json").unwrap();
    failure(
        &run(p, &["junk.json", "-o", "out.rs"]),
        "dtpo-codegen: junk.json: document: invalid JSON",
    );

    let v2 = String::from_utf8(data("small.tree.json"))
        .unwrap()
        .replace("\"version\": 1", "\"version\": 2");
    std::fs::write(p.join("v2.json"), v2).unwrap();
    failure(
        &run(p, &["v2.json", "-o", "out.rs"]),
        "dtpo-codegen: v2.json: field \"version\": version 2",
    );

    // A file name with a newline in an unknown field stays on one line.
    let extra = String::from_utf8(data("small.tree.json"))
        .unwrap()
        .replace("\"env\"", "\"a\\nb\": 1, \"env\"");
    std::fs::write(p.join("extra.json"), extra).unwrap();
    assert!(run(p, &["extra.json", "-o", "extra.rs"]).status.success());
    failure(
        &run(p, &["extra.json", "--strict", "-o", "out.rs"]),
        "dtpo-codegen: extra.json: document: unknown field \"a\\nb\"",
    );

    std::fs::write(p.join("fixed.json"), data("small-fixed.tree.json")).unwrap();
    failure(
        &run(p, &["fixed.json", "--frac-bits", "12", "-o", "out.rs"]),
        "dtpo-codegen: fixed.json: field \"obs_encoding.frac_bits\"",
    );
    failure(
        &run(p, &["fixed.json", "--fn-name", "Act", "-o", "out.rs"]),
        "dtpo-codegen: fixed.json: --fn-name \"Act\"",
    );
    failure(
        &run(p, &["fixed.json", "--obs-bounds", "-1:1,-1:1", "-o", "out.rs"]),
        "dtpo-codegen: fixed.json: --obs-bounds: 2 dimensions given, the tree has 3 observation dimensions",
    );
    failure(
        &run(p, &["fixed.json", "--obs-bounds", "-1:1,1:-1,0:1", "-o", "out.rs"]),
        "dtpo-codegen: fixed.json: --obs-bounds \"-1:1,1:-1,0:1\": expected LOW:HIGH",
    );
    failure(
        &run(p, &["fixed.json", "-o", "no/such/dir/out.rs"]),
        "dtpo-codegen: no/such/dir/out.rs: cannot write",
    );

    // An existing output is left as it was.
    std::fs::write(p.join("kept.rs"), "old").unwrap();
    failure(
        &run(p, &["bad.json", "-o", "kept.rs"]),
        "dtpo-codegen: bad.json: node 1",
    );
    assert_eq!(std::fs::read_to_string(p.join("kept.rs")).unwrap(), "old");
    assert_files(
        p,
        &[
            "bad.json",
            "extra.json",
            "extra.rs",
            "fixed.json",
            "junk.json",
            "kept.rs",
            "v2.json",
        ],
    );

    // Usage errors are clap's, also exit code 2.
    assert_eq!(run(p, &["fixed.json", "--precision", "f64"]).status.code(), Some(2));
}
