//! The import graph of dtpo-train's library: every `crate::` path in `src/` (outside comments)
//! points to a module of the same layer or a lower one, and the modules of one layer import
//! each other without a cycle. The layers, lowest first, are the list in `src/lib.rs`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first; a group folder (`sim/`) is one layer, its files its modules.
const LAYERS: &[&[&str]] = &[
    &["error", "config", "rng"],
    &["learn"],
    &["sim"],
    &["algo"],
    &["store"],
    &["tools"],
    &["paper"],
];
const GROUPS: &[&str] = &["learn", "sim", "algo", "store", "tools", "paper"];

fn layer(first: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&first))
}

/// The module a path names: `group::module` for a grouped one, else its first segment.
fn node(segments: &[&str]) -> String {
    match segments {
        [g, m, ..] if GROUPS.contains(g) => format!("{g}::{m}"),
        [first, ..] => (*first).to_owned(),
        [] => String::new(),
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `(from, to, file:line)` for every `crate::` path of the library.
fn edges() -> Vec<(String, String, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut edges = Vec::new();
    for file in files {
        let rel = file.strip_prefix(&src).unwrap().with_extension("");
        let rel = rel.to_str().unwrap().replace('\\', "/");
        if rel == "main" || rel == "cli" || rel == "lib" || GROUPS.contains(&rel.as_str()) {
            continue; // the binary, and the files that only declare modules
        }
        let from = node(&rel.split('/').collect::<Vec<_>>());
        let text = std::fs::read_to_string(&file).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap();
            assert!(
                !code.contains("crate::{"),
                "{rel}.rs:{}: one module per `use crate::` line, so that this test sees it",
                n + 1
            );
            let mut rest = code;
            while let Some(i) = rest.find("crate::") {
                rest = &rest[i + "crate::".len()..];
                let path: Vec<&str> = rest
                    .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                    .next()
                    .unwrap()
                    .split("::")
                    .filter(|s| !s.is_empty())
                    .collect();
                let to = node(&path);
                if to != from {
                    edges.push((from.clone(), to, format!("{rel}.rs:{}", n + 1)));
                }
            }
        }
    }
    edges
}

#[test]
fn every_import_points_to_the_same_layer_or_a_lower_one() {
    let edges = edges();
    assert!(
        edges.len() > 50,
        "found only {} imports: is the parser broken?",
        edges.len()
    );
    let up: Vec<String> = edges
        .iter()
        .filter_map(|(from, to, at)| {
            let (f, t) = (from.split("::").next().unwrap(), to.split("::").next().unwrap());
            match (layer(f), layer(t)) {
                (Some(lf), Some(lt)) if lt <= lf => None,
                (lf, lt) => Some(format!("{at}: {from} (layer {lf:?}) imports {to} (layer {lt:?})")),
            }
        })
        .collect();
    assert!(up.is_empty(), "imports that run back up:\n{}", up.join("\n"));
}

#[test]
fn the_modules_import_each_other_without_a_cycle() {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut at: BTreeMap<(String, String), String> = BTreeMap::new();
    for (from, to, place) in edges() {
        graph.entry(to.clone()).or_default();
        graph.entry(from.clone()).or_default().insert(to.clone());
        at.entry((from, to)).or_insert(place);
    }
    // Peel off the modules that import nothing left (sinks) or that nothing left imports
    // (sources); what remains lies on a cycle.
    let mut left = graph.clone();
    loop {
        let imported: BTreeSet<&String> = left.values().flatten().filter(|t| left.contains_key(*t)).collect();
        let peel: Vec<String> = left
            .iter()
            .filter(|(n, to)| to.iter().all(|t| !left.contains_key(t)) || !imported.contains(n))
            .map(|(n, _)| n.clone())
            .collect();
        if peel.is_empty() {
            break;
        }
        for n in peel {
            left.remove(&n);
        }
    }
    let cycle: Vec<String> = left
        .iter()
        .flat_map(|(from, to)| {
            to.iter()
                .filter(|t| left.contains_key(*t))
                .map(|t| format!("{}: {from} -> {t}", at[&(from.clone(), t.clone())]))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(cycle.is_empty(), "imports on a cycle:\n{}", cycle.join("\n"));
}
