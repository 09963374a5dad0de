//! `tree.json` format 1: reading with validation, and writing (feature `alloc`).
//!
//! The contract is `docs/tree-format.md` in the repository. The reader accepts any child
//! numbering the format allows (children after parents, one parent each, all reachable) and renumbers the tree
//! into the preorder that [`TreePolicy`] keeps; [`TreeDocument::source_ids`] maps back to the
//! file's node numbers, which every error message uses. The writer prints preorder trees, one node
//! per line, with every `f32` in its shortest round-trip decimal, so that reading what was
//! written gives the same bits.
//!
//! Each rule has its own [`ErrorKind`]; an error's `Display` names the node or field, e.g.
//! `node 5: field "left": child 3 is not after its parent`.
//!
//! Extension within format 1: a node may carry `"samples"` (how many training samples reached it
//! in the final fit); readers that do not know it ignore it, as the format asks.

use crate::fixed::FixedPoint;
use crate::tree::{LeafKind, MAX_DEPTH, MAX_NODES, Node, OwnedTree, TreePolicy, argmax};
use alloc::borrow::ToOwned;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::fmt::{self, Write as _};
use serde_json::{Map, Value};

/// The `format` field's value.
pub const FORMAT_NAME: &str = "dtpo-tree";
/// The only version this crate reads and writes.
pub const FORMAT_VERSION: u64 = 1;
/// How far the probabilities of a discrete leaf may sum away from 1.
pub const PROBABILITY_SUM_TOLERANCE: f32 = 1e-3;

/// The actions a tree's leaves choose and what is sent to the plant for them: tree.json's
/// `action` object. Not the plant's [`ActionSpace`](crate::env::ActionSpace): a discrete tree may
/// drive a continuous plant through a table of commands (the discretization study), so a
/// discrete tree carries its commands where a plant has only a count.
#[derive(Clone, Debug, PartialEq)]
pub enum TreeActions {
    /// Continuous actions within per-dimension bounds; leaves hold a Gaussian.
    Continuous {
        /// Lower bounds.
        low: Vec<f32>,
        /// Upper bounds.
        high: Vec<f32>,
    },
    /// Discrete actions; `values[i]` is the command sent for action `i`.
    Discrete {
        /// Commands per action.
        values: Vec<Vec<f32>>,
    },
}

impl TreeActions {
    /// The leaf kind matching this space.
    pub fn kind(&self) -> LeafKind {
        match self {
            TreeActions::Continuous { low, .. } => LeafKind::Continuous { dim: low.len() as u32 },
            TreeActions::Discrete { values } => LeafKind::Discrete {
                n_actions: values.len() as u32,
            },
        }
    }

    /// Dimensions of the command sent to the plant.
    pub fn command_dim(&self) -> usize {
        match self {
            TreeActions::Continuous { low, .. } => low.len(),
            TreeActions::Discrete { values } => values.first().map_or(0, Vec::len),
        }
    }
}

/// What the tree sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ObsEncoding {
    /// Raw `f32` observations in physical units.
    #[default]
    F32,
    /// Observations quantized by [`FixedPoint::quantize`]; leaf means lie on its grid.
    Fixed(FixedPoint),
}

/// A parsed, validated `tree.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeDocument {
    /// Environment id, e.g. `Pendulum-v1`.
    pub env: String,
    /// One name per observation dimension.
    pub features: Vec<String>,
    /// The action space.
    pub action: TreeActions,
    /// The observation encoding.
    pub obs_encoding: ObsEncoding,
    /// The tree, in preorder.
    pub tree: OwnedTree,
    /// For each preorder node, its number in the file it was read from.
    pub source_ids: Vec<u32>,
    /// Training samples that reached each preorder node, when recorded.
    pub samples: Option<Vec<u64>>,
    /// The `training` object, kept as it was.
    pub training: Map<String, Value>,
}

/// How strict the reader is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Reject fields the format does not define (anywhere but inside `training`).
    pub strict: bool,
}

/// Where an error is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    /// The document as a whole.
    Document,
    /// A field, as a path such as `action.low[1]`.
    Field(String),
    /// A node (the file's numbering), and the field inside it if one is to blame.
    Node {
        /// The node's index in `nodes`.
        node: usize,
        /// The field, if one.
        field: Option<&'static str>,
    },
}

/// What is wrong. Every rule of the format has its own kind.
#[derive(Clone, Debug, PartialEq)]
pub enum ErrorKind {
    /// Not valid JSON.
    Json {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde_json's message.
        message: String,
    },
    /// A required field is absent.
    Missing,
    /// A value of the wrong JSON type.
    WrongType {
        /// What was expected.
        expected: &'static str,
    },
    /// A field the format does not define (strict mode).
    UnknownField(String),
    /// `format` is not `dtpo-tree`.
    WrongFormat(String),
    /// `version` is not 1.
    UnsupportedVersion(u64),
    /// An unknown `kind`.
    UnknownKind(String),
    /// A list that must not be empty is.
    Empty,
    /// A feature name appears twice.
    DuplicateFeature(String),
    /// A list of the wrong length.
    Length {
        /// Expected length.
        expected: usize,
        /// Actual length.
        found: usize,
    },
    /// A number that must be a finite `f32` is not (NaN, infinite, or beyond `f32::MAX`).
    NotFinite,
    /// A lower bound above its upper bound.
    LowAboveHigh,
    /// `frac_bits` outside `0..=31`.
    BadFracBits(u64),
    /// More than 1,000,000 nodes.
    TooManyNodes(usize),
    /// A node deeper than 512.
    TooDeep,
    /// A node with both split and leaf fields.
    Ambiguous,
    /// A node with neither split nor leaf fields.
    NeitherSplitNorLeaf,
    /// A split's feature is not an observation index.
    FeatureOutOfRange(u64),
    /// A child index past the end of `nodes`.
    ChildOutOfRange(u64),
    /// A child index not greater than its parent's.
    ChildNotAfterParent(u64),
    /// A node that is already another node's child.
    SharedChild {
        /// The child.
        child: usize,
        /// Its first parent.
        first_parent: usize,
    },
    /// A node no path from the root reaches.
    Unreachable,
    /// A continuous leaf in a discrete tree, or the reverse.
    LeafKindMismatch,
    /// A leaf mean outside `[low, high]`.
    MeanOutOfBounds,
    /// A standard deviation that is not positive.
    NonPositiveStd,
    /// A discrete leaf's action is not an action index.
    ActionOutOfRange(u64),
    /// A probability outside `[0, 1]`.
    ProbabilityOutOfRange,
    /// Probabilities that do not sum to 1.
    ProbabilitySum(f32),
    /// `action` is not the argmax of `probs` (lowest index on ties).
    NotArgmax {
        /// The argmax.
        expected: usize,
    },
    /// A leaf mean off the fixed-point grid.
    OffGrid,
    /// The renumbered tree breaks a [`TreePolicy`] rule (the reader's own checks should catch
    /// everything first).
    Tree(crate::tree::TreeError),
}

/// A `tree.json` that cannot be used, with where and why.
#[derive(Clone, Debug, PartialEq)]
pub struct FormatError {
    /// Where.
    pub location: Location,
    /// Why.
    pub kind: ErrorKind,
}

impl FormatError {
    fn at(location: Location, kind: ErrorKind) -> Self {
        FormatError { location, kind }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Document => f.write_str("document"),
            Location::Field(path) => write!(f, "field \"{path}\""),
            Location::Node { node, field: None } => write!(f, "node {node}"),
            Location::Node {
                node,
                field: Some(name),
            } => write!(f, "node {node}: field \"{name}\""),
        }
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ErrorKind::Json { line, column, message } => {
                write!(f, "invalid JSON at line {line} column {column}: {message}")
            }
            ErrorKind::Missing => f.write_str("is missing"),
            ErrorKind::WrongType { expected } => write!(f, "expected {expected}"),
            ErrorKind::UnknownField(name) => write!(f, "unknown field {name:?} (strict mode)"),
            ErrorKind::WrongFormat(s) => write!(f, "is {s:?}, expected \"{FORMAT_NAME}\""),
            ErrorKind::UnsupportedVersion(v) => write!(f, "version {v} is not supported (this reader knows version 1)"),
            ErrorKind::UnknownKind(k) => write!(f, "unknown kind {k:?}"),
            ErrorKind::Empty => f.write_str("must not be empty"),
            ErrorKind::DuplicateFeature(name) => write!(f, "feature {name:?} appears twice"),
            ErrorKind::Length { expected, found } => write!(f, "has {found} values, expected {expected}"),
            ErrorKind::NotFinite => f.write_str("is not a finite f32"),
            ErrorKind::LowAboveHigh => f.write_str("low is above high"),
            ErrorKind::BadFracBits(b) => write!(f, "frac_bits {b} is outside 0..=31"),
            ErrorKind::TooManyNodes(n) => write!(f, "{n} nodes is more than the limit of {MAX_NODES}"),
            ErrorKind::TooDeep => write!(f, "lies deeper than the limit of {MAX_DEPTH}"),
            ErrorKind::Ambiguous => f.write_str("has both split fields and leaf fields"),
            ErrorKind::NeitherSplitNorLeaf => f.write_str(
                "is neither a split (feature, threshold, left, right) nor a leaf (mean/std or action/probs)",
            ),
            ErrorKind::FeatureOutOfRange(x) => write!(f, "feature {x} is not an observation index"),
            ErrorKind::ChildOutOfRange(c) => write!(f, "child {c} is past the end of nodes"),
            ErrorKind::ChildNotAfterParent(c) => write!(f, "child {c} is not after its parent"),
            ErrorKind::SharedChild { child, first_parent } => {
                write!(f, "child {child} already has parent {first_parent}")
            }
            ErrorKind::Unreachable => f.write_str("is not reachable from the root"),
            ErrorKind::LeafKindMismatch => f.write_str("leaf does not match the action kind"),
            ErrorKind::MeanOutOfBounds => f.write_str("mean is outside the action bounds"),
            ErrorKind::NonPositiveStd => f.write_str("std must be > 0"),
            ErrorKind::ActionOutOfRange(a) => write!(f, "action {a} is not an action index"),
            ErrorKind::ProbabilityOutOfRange => f.write_str("probability outside [0, 1]"),
            ErrorKind::ProbabilitySum(s) => write!(f, "probabilities sum to {s}, not 1"),
            ErrorKind::NotArgmax { expected } => write!(f, "action is not the argmax of probs ({expected})"),
            ErrorKind::OffGrid => f.write_str("mean is not on the fixed-point grid"),
            ErrorKind::Tree(e) => write!(f, "{e}"),
        }
    }
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.location, self.kind)
    }
}

impl core::error::Error for FormatError {}

type Result<T> = core::result::Result<T, FormatError>;

fn field(path: &str) -> Location {
    Location::Field(path.to_owned())
}

fn node_field(node: usize, name: &'static str) -> Location {
    Location::Node {
        node,
        field: Some(name),
    }
}

fn require<'v>(map: &'v Map<String, Value>, key: &str, loc: impl FnOnce() -> Location) -> Result<&'v Value> {
    map.get(key).ok_or_else(|| FormatError::at(loc(), ErrorKind::Missing))
}

fn as_object(v: &Value, loc: impl FnOnce() -> Location) -> Result<&Map<String, Value>> {
    v.as_object()
        .ok_or_else(|| FormatError::at(loc(), ErrorKind::WrongType { expected: "an object" }))
}

fn as_array(v: &Value, loc: impl FnOnce() -> Location) -> Result<&Vec<Value>> {
    v.as_array()
        .ok_or_else(|| FormatError::at(loc(), ErrorKind::WrongType { expected: "an array" }))
}

fn as_str(v: &Value, loc: impl FnOnce() -> Location) -> Result<&str> {
    v.as_str()
        .ok_or_else(|| FormatError::at(loc(), ErrorKind::WrongType { expected: "a string" }))
}

fn as_u64(v: &Value, loc: impl FnOnce() -> Location) -> Result<u64> {
    v.as_u64().ok_or_else(|| {
        FormatError::at(
            loc(),
            ErrorKind::WrongType {
                expected: "a non-negative integer",
            },
        )
    })
}

fn as_f32(v: &Value, loc: impl Fn() -> Location) -> Result<f32> {
    let x = v
        .as_f64()
        .ok_or_else(|| FormatError::at(loc(), ErrorKind::WrongType { expected: "a number" }))?;
    let x = x as f32;
    if x.is_finite() {
        Ok(x)
    } else {
        Err(FormatError::at(loc(), ErrorKind::NotFinite))
    }
}

fn f32_list(v: &Value, loc: impl Fn() -> Location) -> Result<Vec<f32>> {
    as_array(v, &loc)?.iter().map(|x| as_f32(x, &loc)).collect()
}

fn check_known(map: &Map<String, Value>, known: &[&str], strict: bool, loc: impl Fn() -> Location) -> Result<()> {
    if strict && let Some(key) = map.keys().find(|k| !known.contains(&k.as_str())) {
        return Err(FormatError::at(loc(), ErrorKind::UnknownField(key.clone())));
    }
    Ok(())
}

/// Parses and validates a `tree.json`.
pub fn read_tree_json(bytes: &[u8], options: ReadOptions) -> Result<TreeDocument> {
    let value: Value = serde_json::from_slice(bytes).map_err(|e| {
        FormatError::at(
            Location::Document,
            ErrorKind::Json {
                line: e.line(),
                column: e.column(),
                message: e.to_string(),
            },
        )
    })?;
    read_tree_value(&value, options)
}

const TOP_FIELDS: &[&str] = &[
    "format",
    "version",
    "env",
    "features",
    "action",
    "obs_encoding",
    "nodes",
    "training",
];
const SPLIT_FIELDS: &[&str] = &["feature", "threshold", "left", "right"];
const CONTINUOUS_FIELDS: &[&str] = &["mean", "std"];
const DISCRETE_FIELDS: &[&str] = &["action", "probs"];

/// Validates an already parsed JSON value.
pub fn read_tree_value(value: &Value, options: ReadOptions) -> Result<TreeDocument> {
    let top = as_object(value, || Location::Document)?;
    check_known(top, TOP_FIELDS, options.strict, || Location::Document)?;
    let format = as_str(require(top, "format", || field("format"))?, || field("format"))?;
    if format != FORMAT_NAME {
        return Err(FormatError::at(
            field("format"),
            ErrorKind::WrongFormat(format.to_owned()),
        ));
    }
    let version = as_u64(require(top, "version", || field("version"))?, || field("version"))?;
    if version != FORMAT_VERSION {
        return Err(FormatError::at(
            field("version"),
            ErrorKind::UnsupportedVersion(version),
        ));
    }
    let env = as_str(require(top, "env", || field("env"))?, || field("env"))?.to_owned();
    let features = read_features(require(top, "features", || field("features"))?)?;
    let action = read_action(require(top, "action", || field("action"))?, options)?;
    let obs_encoding = match top.get("obs_encoding") {
        Some(v) => read_encoding(v, options)?,
        None => return Err(FormatError::at(field("obs_encoding"), ErrorKind::Missing)),
    };
    let training = match top.get("training") {
        Some(v) => as_object(v, || field("training"))?.clone(),
        None => Map::new(),
    };
    let nodes = as_array(require(top, "nodes", || field("nodes"))?, || field("nodes"))?;
    let (tree, source_ids, samples) = read_nodes(nodes, features.len(), &action, obs_encoding, options)?;
    Ok(TreeDocument {
        env,
        features,
        action,
        obs_encoding,
        tree,
        source_ids,
        samples,
        training,
    })
}

fn read_features(v: &Value) -> Result<Vec<String>> {
    let list = as_array(v, || field("features"))?;
    if list.is_empty() {
        return Err(FormatError::at(field("features"), ErrorKind::Empty));
    }
    let mut names: Vec<String> = Vec::with_capacity(list.len());
    for (i, x) in list.iter().enumerate() {
        let loc = || field(&format!("features[{i}]"));
        let name = as_str(x, loc)?;
        if name.is_empty() {
            return Err(FormatError::at(loc(), ErrorKind::Empty));
        }
        if names.iter().any(|n| n == name) {
            return Err(FormatError::at(loc(), ErrorKind::DuplicateFeature(name.to_owned())));
        }
        names.push(name.to_owned());
    }
    Ok(names)
}

fn read_action(v: &Value, options: ReadOptions) -> Result<TreeActions> {
    let map = as_object(v, || field("action"))?;
    let kind = as_str(require(map, "kind", || field("action.kind"))?, || field("action.kind"))?;
    match kind {
        "continuous" => {
            check_known(map, &["kind", "low", "high"], options.strict, || field("action"))?;
            let low = f32_list(require(map, "low", || field("action.low"))?, || field("action.low"))?;
            let high = f32_list(require(map, "high", || field("action.high"))?, || field("action.high"))?;
            if low.is_empty() {
                return Err(FormatError::at(field("action.low"), ErrorKind::Empty));
            }
            if high.len() != low.len() {
                return Err(FormatError::at(
                    field("action.high"),
                    ErrorKind::Length {
                        expected: low.len(),
                        found: high.len(),
                    },
                ));
            }
            if let Some(i) = low.iter().zip(&high).position(|(l, h)| l > h) {
                return Err(FormatError::at(
                    field(&format!("action.low[{i}]")),
                    ErrorKind::LowAboveHigh,
                ));
            }
            Ok(TreeActions::Continuous { low, high })
        }
        "discrete" => {
            check_known(map, &["kind", "values"], options.strict, || field("action"))?;
            let list = as_array(require(map, "values", || field("action.values"))?, || {
                field("action.values")
            })?;
            if list.is_empty() {
                return Err(FormatError::at(field("action.values"), ErrorKind::Empty));
            }
            let mut values: Vec<Vec<f32>> = Vec::with_capacity(list.len());
            for (i, row) in list.iter().enumerate() {
                let loc = || field(&format!("action.values[{i}]"));
                let row = f32_list(row, loc)?;
                let expected = values.first().map_or(row.len().max(1), Vec::len);
                if row.len() != expected {
                    return Err(FormatError::at(
                        loc(),
                        ErrorKind::Length {
                            expected,
                            found: row.len(),
                        },
                    ));
                }
                values.push(row);
            }
            Ok(TreeActions::Discrete { values })
        }
        other => Err(FormatError::at(
            field("action.kind"),
            ErrorKind::UnknownKind(other.to_owned()),
        )),
    }
}

fn read_encoding(v: &Value, options: ReadOptions) -> Result<ObsEncoding> {
    let map = as_object(v, || field("obs_encoding"))?;
    let kind = as_str(require(map, "kind", || field("obs_encoding.kind"))?, || {
        field("obs_encoding.kind")
    })?;
    match kind {
        "f32" => {
            check_known(map, &["kind"], options.strict, || field("obs_encoding"))?;
            Ok(ObsEncoding::F32)
        }
        "fixed" => {
            check_known(map, &["kind", "frac_bits"], options.strict, || field("obs_encoding"))?;
            let loc = || field("obs_encoding.frac_bits");
            let bits = as_u64(require(map, "frac_bits", loc)?, loc)?;
            let format = u8::try_from(bits)
                .ok()
                .and_then(FixedPoint::new)
                .ok_or_else(|| FormatError::at(loc(), ErrorKind::BadFracBits(bits)))?;
            Ok(ObsEncoding::Fixed(format))
        }
        other => Err(FormatError::at(
            field("obs_encoding.kind"),
            ErrorKind::UnknownKind(other.to_owned()),
        )),
    }
}

/// A node as read from the file, before renumbering.
enum RawNode {
    Split {
        feature: u32,
        threshold: f32,
        left: usize,
        right: usize,
    },
    Leaf {
        params: Vec<f32>,
    },
}

fn read_nodes(
    list: &[Value],
    obs_dim: usize,
    action: &TreeActions,
    encoding: ObsEncoding,
    options: ReadOptions,
) -> Result<(OwnedTree, Vec<u32>, Option<Vec<u64>>)> {
    let n = list.len();
    if n == 0 {
        return Err(FormatError::at(field("nodes"), ErrorKind::Empty));
    }
    if n > MAX_NODES {
        return Err(FormatError::at(field("nodes"), ErrorKind::TooManyNodes(n)));
    }
    let mut raw = Vec::with_capacity(n);
    let mut samples = Vec::with_capacity(n);
    let mut any_samples = false;
    for (i, v) in list.iter().enumerate() {
        let map = as_object(v, || Location::Node { node: i, field: None })?;
        if let Some(s) = map.get("samples") {
            samples.push(as_u64(s, || node_field(i, "samples"))?);
            any_samples = true;
        } else {
            samples.push(0);
        }
        raw.push(read_node(i, map, n, obs_dim, action, encoding, options)?);
    }
    // One parent each, children after parents: then every node is reachable (by induction on the
    // index) and the parent array gives depths in one pass.
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (i, node) in raw.iter().enumerate() {
        if let RawNode::Split { left, right, .. } = *node {
            for (child, name) in [(left, "left"), (right, "right")] {
                if let Some(first_parent) = parent[child] {
                    return Err(FormatError::at(
                        node_field(i, name),
                        ErrorKind::SharedChild { child, first_parent },
                    ));
                }
                parent[child] = Some(i);
            }
        }
    }
    let mut depth = vec![0usize; n];
    for j in 1..n {
        let Some(p) = parent[j] else {
            return Err(FormatError::at(
                Location::Node { node: j, field: None },
                ErrorKind::Unreachable,
            ));
        };
        depth[j] = depth[p] + 1;
        if depth[j] > MAX_DEPTH {
            return Err(FormatError::at(
                Location::Node { node: j, field: None },
                ErrorKind::TooDeep,
            ));
        }
    }
    // Renumber into preorder.
    let mut order = Vec::with_capacity(n);
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        order.push(i);
        if let RawNode::Split { left, right, .. } = raw[i] {
            stack.push(right);
            stack.push(left);
        }
    }
    let mut new_index = vec![0u32; n];
    for (pos, old) in order.iter().enumerate() {
        new_index[*old] = pos as u32;
    }
    let kind = action.kind();
    let mut nodes = Vec::with_capacity(n);
    let mut params = Vec::with_capacity(n.div_ceil(2) * kind.stride());
    let mut n_leaves = 0u32;
    for old in &order {
        match &raw[*old] {
            RawNode::Split {
                feature,
                threshold,
                left,
                right,
            } => nodes.push(Node::Split {
                feature: *feature,
                threshold: *threshold,
                left: new_index[*left],
                right: new_index[*right],
            }),
            RawNode::Leaf { params: p } => {
                nodes.push(Node::Leaf { leaf: n_leaves });
                params.extend_from_slice(p);
                n_leaves += 1;
            }
        }
    }
    // The checks above cover every rule TreePolicy enforces; this is defence in depth.
    let tree = TreePolicy::new(obs_dim, kind, nodes, params)
        .map_err(|e| FormatError::at(field("nodes"), ErrorKind::Tree(e)))?;
    let source_ids = order.iter().map(|i| *i as u32).collect();
    let samples = any_samples.then(|| order.iter().map(|i| samples[*i]).collect());
    Ok((tree, source_ids, samples))
}

fn read_node(
    i: usize,
    map: &Map<String, Value>,
    n: usize,
    obs_dim: usize,
    action: &TreeActions,
    encoding: ObsEncoding,
    options: ReadOptions,
) -> Result<RawNode> {
    let has = |keys: &[&str]| keys.iter().any(|k| map.contains_key(*k));
    let (is_split, is_cont, is_disc) = (has(SPLIT_FIELDS), has(CONTINUOUS_FIELDS), has(DISCRETE_FIELDS));
    let node_loc = || Location::Node { node: i, field: None };
    match (is_split, is_cont, is_disc) {
        (false, false, false) => return Err(FormatError::at(node_loc(), ErrorKind::NeitherSplitNorLeaf)),
        (true, false, false) | (false, true, false) | (false, false, true) => {}
        _ => return Err(FormatError::at(node_loc(), ErrorKind::Ambiguous)),
    }
    let known: &[&str] = if is_split {
        SPLIT_FIELDS
    } else if is_cont {
        CONTINUOUS_FIELDS
    } else {
        DISCRETE_FIELDS
    };
    if options.strict
        && let Some(key) = map
            .keys()
            .find(|k| !known.contains(&k.as_str()) && k.as_str() != "samples")
    {
        return Err(FormatError::at(node_loc(), ErrorKind::UnknownField(key.clone())));
    }
    let get = |name: &'static str| require(map, name, || node_field(i, name));
    if is_split {
        let feature = as_u64(get("feature")?, || node_field(i, "feature"))?;
        if feature >= obs_dim as u64 {
            return Err(FormatError::at(
                node_field(i, "feature"),
                ErrorKind::FeatureOutOfRange(feature),
            ));
        }
        let threshold = as_f32(get("threshold")?, || node_field(i, "threshold"))?;
        let child = |name: &'static str| -> Result<usize> {
            let c = as_u64(get(name)?, || node_field(i, name))?;
            if c >= n as u64 {
                return Err(FormatError::at(node_field(i, name), ErrorKind::ChildOutOfRange(c)));
            }
            if c <= i as u64 {
                return Err(FormatError::at(node_field(i, name), ErrorKind::ChildNotAfterParent(c)));
            }
            Ok(c as usize)
        };
        let left = child("left")?;
        let right = child("right")?;
        if left == right {
            return Err(FormatError::at(
                node_field(i, "right"),
                ErrorKind::SharedChild {
                    child: right,
                    first_parent: i,
                },
            ));
        }
        return Ok(RawNode::Split {
            feature: feature as u32,
            threshold,
            left,
            right,
        });
    }
    match action {
        TreeActions::Continuous { low, high } => {
            if !is_cont {
                return Err(FormatError::at(node_loc(), ErrorKind::LeafKindMismatch));
            }
            let dim = low.len();
            let mean = f32_list(get("mean")?, || node_field(i, "mean"))?;
            let std = f32_list(get("std")?, || node_field(i, "std"))?;
            for (values, name) in [(&mean, "mean"), (&std, "std")] {
                if values.len() != dim {
                    return Err(FormatError::at(
                        node_field(i, name),
                        ErrorKind::Length {
                            expected: dim,
                            found: values.len(),
                        },
                    ));
                }
            }
            for d in 0..dim {
                if !(low[d] <= mean[d] && mean[d] <= high[d]) {
                    return Err(FormatError::at(node_field(i, "mean"), ErrorKind::MeanOutOfBounds));
                }
                if std[d] <= 0.0 {
                    return Err(FormatError::at(node_field(i, "std"), ErrorKind::NonPositiveStd));
                }
                if let ObsEncoding::Fixed(fp) = encoding
                    && !fp.is_on_grid(mean[d])
                {
                    return Err(FormatError::at(node_field(i, "mean"), ErrorKind::OffGrid));
                }
            }
            let mut params = mean;
            params.extend_from_slice(&std);
            Ok(RawNode::Leaf { params })
        }
        TreeActions::Discrete { values } => {
            if !is_disc {
                return Err(FormatError::at(node_loc(), ErrorKind::LeafKindMismatch));
            }
            let k = values.len();
            let a = as_u64(get("action")?, || node_field(i, "action"))?;
            if a >= k as u64 {
                return Err(FormatError::at(node_field(i, "action"), ErrorKind::ActionOutOfRange(a)));
            }
            let probs = f32_list(get("probs")?, || node_field(i, "probs"))?;
            if probs.len() != k {
                return Err(FormatError::at(
                    node_field(i, "probs"),
                    ErrorKind::Length {
                        expected: k,
                        found: probs.len(),
                    },
                ));
            }
            if probs.iter().any(|p| !(0.0..=1.0).contains(p)) {
                return Err(FormatError::at(
                    node_field(i, "probs"),
                    ErrorKind::ProbabilityOutOfRange,
                ));
            }
            let sum: f32 = probs.iter().sum();
            if (sum - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
                return Err(FormatError::at(node_field(i, "probs"), ErrorKind::ProbabilitySum(sum)));
            }
            let expected = argmax(&probs);
            if a as usize != expected {
                return Err(FormatError::at(
                    node_field(i, "action"),
                    ErrorKind::NotArgmax { expected },
                ));
            }
            Ok(RawNode::Leaf { params: probs })
        }
    }
}

/// Shortest decimal that reads back as the same `f32` (serde_json prints with ryu).
fn f32_text(x: f32) -> String {
    serde_json::to_string(&x).unwrap_or_else(|_| "0.0".to_owned())
}

fn f32_array(values: &[f32]) -> String {
    let items: Vec<String> = values.iter().map(|v| f32_text(*v)).collect();
    format!("[{}]", items.join(", "))
}

fn json_string(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".to_owned())
}

impl TreeDocument {
    /// A document for a tree with raw `f32` observations, no training metadata and identity ids.
    pub fn new(env: &str, features: &[&str], action: TreeActions, tree: OwnedTree) -> Self {
        let n = tree.nodes().len() as u32;
        TreeDocument {
            env: env.to_owned(),
            features: features.iter().map(|s| (*s).to_owned()).collect(),
            action,
            obs_encoding: ObsEncoding::F32,
            tree,
            source_ids: (0..n).collect(),
            samples: None,
            training: Map::new(),
        }
    }

    /// Writes format 1: the header fields, then one node per line, then `training`.
    pub fn to_json(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail; the results are ignored on purpose.
        let _ = writeln!(out, "{{");
        let _ = writeln!(out, "  \"format\": \"{FORMAT_NAME}\",");
        let _ = writeln!(out, "  \"version\": {FORMAT_VERSION},");
        let _ = writeln!(out, "  \"env\": {},", json_string(&self.env));
        let names: Vec<String> = self.features.iter().map(|f| json_string(f)).collect();
        let _ = writeln!(out, "  \"features\": [{}],", names.join(", "));
        match &self.action {
            TreeActions::Continuous { low, high } => {
                let _ = writeln!(
                    out,
                    "  \"action\": {{\"kind\": \"continuous\", \"low\": {}, \"high\": {}}},",
                    f32_array(low),
                    f32_array(high)
                );
            }
            TreeActions::Discrete { values } => {
                let rows: Vec<String> = values.iter().map(|r| f32_array(r)).collect();
                let _ = writeln!(
                    out,
                    "  \"action\": {{\"kind\": \"discrete\", \"values\": [{}]}},",
                    rows.join(", ")
                );
            }
        }
        match self.obs_encoding {
            ObsEncoding::F32 => {
                let _ = writeln!(out, "  \"obs_encoding\": {{\"kind\": \"f32\"}},");
            }
            ObsEncoding::Fixed(fp) => {
                let _ = writeln!(
                    out,
                    "  \"obs_encoding\": {{\"kind\": \"fixed\", \"frac_bits\": {}}},",
                    fp.frac_bits()
                );
            }
        }
        let _ = writeln!(out, "  \"nodes\": [");
        let count = self.tree.nodes().len();
        for (i, node) in self.tree.nodes().iter().enumerate() {
            let mut line = match *node {
                Node::Split {
                    feature,
                    threshold,
                    left,
                    right,
                } => format!(
                    "{{\"feature\": {feature}, \"threshold\": {}, \"left\": {left}, \"right\": {right}",
                    f32_text(threshold)
                ),
                Node::Leaf { leaf } => match self.tree.leaf_by_id(leaf as usize) {
                    Some(crate::tree::Leaf::Continuous { mean, std }) => {
                        format!("{{\"mean\": {}, \"std\": {}", f32_array(mean), f32_array(std))
                    }
                    Some(crate::tree::Leaf::Discrete { action, probs }) => {
                        format!("{{\"action\": {action}, \"probs\": {}", f32_array(probs))
                    }
                    None => "{".to_owned(),
                },
            };
            if let Some(s) = self.samples.as_ref().and_then(|s| s.get(i)) {
                let _ = write!(line, ", \"samples\": {s}");
            }
            let comma = if i + 1 < count { "," } else { "" };
            let _ = writeln!(out, "    {line}}}{comma}");
        }
        let _ = writeln!(out, "  ],");
        let training =
            serde_json::to_string_pretty(&Value::Object(self.training.clone())).unwrap_or_else(|_| "{}".to_owned());
        let training = training.replace('\n', "\n  ");
        let _ = writeln!(out, "  \"training\": {training}");
        let _ = writeln!(out, "}}");
        out
    }
}

#[cfg(test)]
mod tests;
