//! The min-expected layout: the comparisons of a decision structure rearranged into the tree
//! that makes the fewest comparisons per call on average under an input model, and that decides
//! every input exactly as the structure does.
//!
//! # Why the decisions cannot change
//! On each feature, sort the structure's distinct thresholds, `b_0 < b_1 < … < b_{n-1}` (compared
//! as the tests compare: `-0.0` and `0.0` are one threshold). They cut the feature's values into
//! `n + 1` *intervals*, `(-∞, b_0]`, `(b_0, b_1]`, …, `(b_{n-1}, +∞]`, and a test `x <= b_j` holds
//! on exactly the intervals `0..=j`. NaN fails every test, so it goes right wherever the top
//! interval does. A *cell* is one interval per feature: every tree made of these tests gives
//! every input of a cell the same output. The search below only ever ends a branch at a region (a
//! range of intervals per feature) whose cells all have the same output — compared as the
//! structure compares them, by bits — and returns that output there. So the new tree agrees
//! with the structure on every cell, hence on every input, NaN and ±∞ included.
//!
//! # What it minimizes
//! A comparison at a node costs the probability that an input reaches the node's region, so a
//! tree's expected comparisons per call is the sum of its internal nodes' region probabilities.
//! The probability of a cell comes from the input model: each output region of the structure (a
//! leaf box) gets a mass — its share of the training samples when the tree records them, else its
//! volume within the observation box — spread uniformly over the part of the box inside the
//! observation box. A region whose cells share one output is a leaf (cost 0); any other costs
//! `P(region) + min over its splits of cost(left) + cost(right)`, tabulated for every region
//! bottom-up (no recursion, so no stack limit). Ties within [`TIE`] go to fewer comparisons, then
//! to the first split found (features in order, thresholds ascending): the same tree always gives
//! the same bytes. The number of regions grows like the product over features of (intervals)²/2, so the
//! search runs only up to [`MAX_REGIONS`] regions and [`MAX_WORK`] split evaluations; a larger
//! tree keeps its trained layout.

use crate::ir::{Assembler, Ir, IrNode, Stats, Test};
use crate::options::Layout;
use std::collections::HashMap;
use std::hash::Hash;

/// The most regions the search tabulates (24 bytes each).
pub(crate) const MAX_REGIONS: usize = 1 << 19;
/// The most candidate splits the search may have to evaluate (about 5 ns each on the 2-core
/// x86-64 the figures come from: at most some 20 ms per function).
pub(crate) const MAX_WORK: f64 = 4_000_000.0;
/// Expected costs closer than this count as equal (probabilities sum to 1).
const TIE: f64 = 1e-12;
/// A region whose cells do not all have the same output.
const MIXED: u32 = u32::MAX;

/// How inputs are distributed, for the expected cost.
#[derive(Clone, Copy, Debug)]
pub(crate) struct InputModel<'a> {
    /// `[low, high]` per observation dimension, `low < high`, finite.
    pub bounds: &'a [(f32, f32)],
    /// Training samples per preorder tree node, when the tree records them.
    pub samples: Option<&'a [u64]>,
}

/// One threshold of a feature, with the test that compares against it.
#[derive(Clone, Copy, Debug)]
struct Cut {
    bound: f64,
    test: Test,
    /// The tree's `f32` threshold (for comments, and as the coordinate of the cut).
    threshold: f32,
}

/// An output region of the structure: its IR leaf, the interval range it covers on every
/// feature, and how many comparisons reach it.
#[derive(Clone, Debug)]
struct Piece {
    leaf: usize,
    lo: Vec<u32>,
    hi: Vec<u32>,
    depth: u32,
}

/// The structure cut into intervals, with the input model's mass of every piece.
pub(crate) struct Grid<'a, L> {
    ir: &'a Ir<L>,
    /// Per feature, the distinct thresholds in increasing order.
    cuts: Vec<Vec<Cut>>,
    pieces: Vec<Piece>,
    /// Per feature and interval: the fraction of the observation box's width inside it.
    widths: Vec<Vec<f64>>,
    /// Per feature: `below[i]`, the widths of the intervals before `i`, summed.
    below: Vec<Vec<f64>>,
    /// Per piece: probability density relative to volume (mass / volume), normalized so that
    /// the pieces' masses sum to 1.
    density: Vec<f64>,
}

/// What the search found.
pub(crate) enum Search<L> {
    /// The min-expected tree and its expected comparisons per call.
    Found(Ir<L>, f64),
    /// More regions (or split evaluations) than the limits allow; the count of regions.
    TooLarge(f64),
}

impl<'a, L: Clone + Eq + Hash> Grid<'a, L> {
    /// Cuts `ir` (a structure over `obs_dim` features) into intervals and weighs its pieces.
    pub fn new(ir: &'a Ir<L>, obs_dim: usize, model: &InputModel<'_>) -> Self {
        // The tests in preorder, so that of equal thresholds the first one seen is kept.
        let mut cuts: Vec<Vec<Cut>> = vec![Vec::new(); obs_dim];
        let mut stack = vec![ir.root];
        while let Some(i) = stack.pop() {
            if let IrNode::Split {
                feature,
                test,
                threshold,
                left,
                right,
            } = &ir.nodes[i]
            {
                cuts[*feature].push(Cut {
                    bound: test.bound(),
                    test: *test,
                    threshold: *threshold,
                });
                stack.push(*right);
                stack.push(*left);
            }
        }
        for list in &mut cuts {
            // Stable (equal bounds keep preorder; -0.0 sorts before 0.0); dedup keeps the first.
            list.sort_by(|a, b| a.bound.total_cmp(&b.bound));
            list.dedup_by(|b, a| a.bound == b.bound);
        }
        let index = |f: usize, bound: f64| cuts[f].partition_point(|c| c.bound < bound) as u32;
        // The pieces: walk down with the interval range per feature.
        let mut pieces = Vec::new();
        let full: Vec<u32> = cuts.iter().map(|c| c.len() as u32).collect();
        let mut stack = vec![(ir.root, vec![0u32; obs_dim], full, 0u32)];
        while let Some((i, lo, hi, depth)) = stack.pop() {
            match &ir.nodes[i] {
                IrNode::Leaf { .. } => pieces.push(Piece { leaf: i, lo, hi, depth }),
                IrNode::Split {
                    feature,
                    test,
                    left,
                    right,
                    ..
                } => {
                    let (f, j) = (*feature, index(*feature, test.bound()));
                    let (mut left_hi, mut right_lo) = (hi.clone(), lo.clone());
                    left_hi[f] = hi[f].min(j);
                    right_lo[f] = lo[f].max(j + 1);
                    // A side without intervals holds no cells (path pruning leaves none; defensive).
                    if lo[f] <= left_hi[f] {
                        stack.push((*left, lo.clone(), left_hi, depth + 1));
                    }
                    if right_lo[f] <= hi[f] {
                        stack.push((*right, right_lo, hi, depth + 1));
                    }
                }
            }
        }
        // Interval widths as fractions of the observation box, the cut's f32 threshold as its
        // coordinate (for an integer test too: q <= threshold(t) iff dequantize(q) <= t).
        let widths: Vec<Vec<f64>> = cuts
            .iter()
            .enumerate()
            .map(|(f, list)| {
                let (low, high) = model
                    .bounds
                    .get(f)
                    .map_or((0.0, 1.0), |&(l, h)| (f64::from(l), f64::from(h)));
                let edge = |i: usize| list.get(i).map_or(f64::INFINITY, |c| f64::from(c.threshold));
                (0..=list.len())
                    .map(|i| {
                        let below = if i == 0 { f64::NEG_INFINITY } else { edge(i - 1) };
                        let above = edge(i);
                        (above.min(high) - below.max(low)).max(0.0) / (high - low)
                    })
                    .collect()
            })
            .collect();
        let below = widths
            .iter()
            .map(|w| {
                let mut sum = 0.0;
                let mut out = vec![0.0];
                out.extend(w.iter().map(|x| {
                    sum += x;
                    sum
                }));
                out
            })
            .collect();
        let mut grid = Grid {
            ir,
            cuts,
            pieces,
            widths,
            below,
            density: Vec::new(),
        };
        grid.density = grid.densities(model);
        grid
    }

    /// A piece's volume as a fraction of the observation box.
    fn volume(&self, piece: &Piece) -> f64 {
        (0..self.cuts.len())
            .map(|f| self.below[f][piece.hi[f] as usize + 1] - self.below[f][piece.lo[f] as usize])
            .product()
    }

    fn densities(&self, model: &InputModel<'_>) -> Vec<f64> {
        let volumes: Vec<f64> = self.pieces.iter().map(|p| self.volume(p)).collect();
        let uniform = || vec![1.0 / volumes.iter().sum::<f64>().max(f64::MIN_POSITIVE); volumes.len()];
        let Some(samples) = model.samples else {
            return uniform();
        };
        // Samples on pieces with no volume inside the box cannot be placed; they are left out.
        let counts: Vec<f64> = self
            .pieces
            .iter()
            .zip(&volumes)
            .map(|(p, v)| match &self.ir.nodes[p.leaf] {
                IrNode::Leaf { sources, .. } if *v > 0.0 => {
                    sources.iter().filter_map(|s| samples.get(*s)).sum::<u64>() as f64
                }
                _ => 0.0,
            })
            .collect();
        let total: f64 = counts.iter().sum();
        if total <= 0.0 {
            return uniform();
        }
        counts
            .iter()
            .zip(&volumes)
            .map(|(c, v)| if *v > 0.0 { c / total / v } else { 0.0 })
            .collect()
    }

    /// The structure's own expected comparisons per call: each piece's mass times its depth.
    pub fn expected_cost(&self) -> f64 {
        self.pieces
            .iter()
            .zip(&self.density)
            .map(|(p, d)| d * self.volume(p) * f64::from(p.depth))
            .sum()
    }

    /// Features with at least one threshold, in order.
    fn active(&self) -> Vec<usize> {
        (0..self.cuts.len()).filter(|f| !self.cuts[*f].is_empty()).collect()
    }

    /// How many regions the search would tabulate, and how many splits it would evaluate.
    pub fn search_size(&self) -> (f64, f64) {
        let ranges: Vec<f64> = self
            .active()
            .iter()
            .map(|f| {
                let m = (self.cuts[*f].len() + 1) as f64;
                m * (m + 1.0) / 2.0
            })
            .collect();
        let regions: f64 = ranges.iter().product();
        let work = self
            .active()
            .iter()
            .zip(&ranges)
            .map(|(f, t)| {
                // Σ over the feature's ranges of their splits: Σ_len (m - len) · len.
                let m = self.cuts[*f].len() + 1;
                let splits: f64 = (0..m).map(|len| ((m - len) * len) as f64).sum();
                splits * regions / t
            })
            .sum();
        (regions, work)
    }

    /// The min-expected tree (`size_first`: the min-size tree, of those the min-expected one), or
    /// how many regions it would have taken.
    pub fn search(&self, size_first: bool) -> Search<L> {
        let (regions, work) = self.search_size();
        if regions > MAX_REGIONS as f64 || work > MAX_WORK {
            return Search::TooLarge(regions);
        }
        let table = Table::fill(self, size_first);
        let (ir, cost) = table.tree(self);
        Search::Found(ir, cost)
    }
}

/// One feature of the search: its interval ranges `[lo, lo + len]`, numbered row by row from
/// the last `lo` down, `len` ascending within a row, so that every sub-range of a range has a
/// smaller number and the ranges `[lo, lo + j]` have consecutive ones.
struct Dim {
    feature: usize,
    /// `row[lo]`: the number of `[lo, lo]`.
    row: Vec<usize>,
    lo: Vec<u32>,
    len: Vec<u32>,
    /// Region-number stride.
    stride: usize,
    /// Cell-number stride.
    cell_stride: usize,
}

impl Dim {
    fn range(&self, lo: u32, len: u32) -> usize {
        self.row[lo as usize] + len as usize
    }
}

/// Every region's probability, output (or [`MIXED`]), and best cost and size. A region is one
/// range per active feature, numbered in mixed radix; its sub-regions have smaller numbers.
struct Table<L> {
    /// What the best tree minimizes first.
    size_first: bool,
    dims: Vec<Dim>,
    prob: Vec<f64>,
    entries: Vec<Entry>,
    /// Per cell: its piece.
    cell_piece: Vec<u32>,
    /// Per output class: its value.
    values: Vec<L>,
}

impl<L: Clone + Eq + Hash> Table<L> {
    fn fill(grid: &Grid<'_, L>, size_first: bool) -> Self {
        let mut dims = Vec::new();
        let (mut stride, mut cell_stride) = (1usize, 1usize);
        for f in grid.active() {
            let m = grid.cuts[f].len() + 1;
            let mut row = vec![0; m];
            let (mut lo, mut len) = (Vec::new(), Vec::new());
            for start in (0..m).rev() {
                row[start] = lo.len();
                for l in 0..m - start {
                    lo.push(start as u32);
                    len.push(l as u32);
                }
            }
            let ranges = lo.len();
            dims.push(Dim {
                feature: f,
                row,
                lo,
                len,
                stride,
                cell_stride,
            });
            stride *= ranges;
            cell_stride *= m;
        }
        let (n_regions, n_cells) = (stride, cell_stride);
        // The cells: each piece's output class and probability density, spread over its cells.
        let mut class_of: HashMap<L, u32> = HashMap::new();
        let mut values = Vec::new();
        let mut cell_class = vec![0u32; n_cells];
        let mut cell_prob = vec![0f64; n_cells];
        let mut cell_piece = vec![0u32; n_cells];
        for (p, (piece, density)) in grid.pieces.iter().zip(&grid.density).enumerate() {
            let IrNode::Leaf { value, .. } = &grid.ir.nodes[piece.leaf] else {
                continue;
            };
            let class = *class_of.entry(value.clone()).or_insert_with(|| {
                values.push(value.clone());
                (values.len() - 1) as u32
            });
            let lo: Vec<u32> = dims.iter().map(|d| piece.lo[d.feature]).collect();
            let hi: Vec<u32> = dims.iter().map(|d| piece.hi[d.feature]).collect();
            for_each_cell(&lo, &hi, |at| {
                let mut cell = 0;
                let mut p_cell = *density;
                for (d, i) in dims.iter().zip(at) {
                    cell += *i as usize * d.cell_stride;
                    p_cell *= grid.widths[d.feature][*i as usize];
                }
                cell_class[cell] = class;
                cell_prob[cell] = p_cell;
                cell_piece[cell] = p as u32;
            });
        }
        let mut table = Table {
            size_first,
            dims,
            prob: vec![0.0; n_regions],
            entries: vec![
                Entry {
                    cost: 0.0,
                    nodes: 0,
                    class: 0
                };
                n_regions
            ],
            cell_piece,
            values,
        };
        let mut r = vec![0usize; table.dims.len()];
        for k in 0..n_regions {
            match (0..r.len()).find(|&d| table.dims[d].len[r[d]] > 0) {
                None => {
                    let cell: usize = table
                        .dims
                        .iter()
                        .zip(&r)
                        .map(|(d, &ri)| d.lo[ri] as usize * d.cell_stride)
                        .sum();
                    table.prob[k] = cell_prob[cell];
                    table.entries[k].class = cell_class[cell];
                }
                Some(d) => {
                    // Probability and purity from the first interval of the first feature that
                    // has more than one, and the rest.
                    let (a, b) = {
                        let dim = &table.dims[d];
                        let (lo, len) = (dim.lo[r[d]], dim.len[r[d]]);
                        let base = k - r[d] * dim.stride;
                        (
                            base + dim.range(lo, 0) * dim.stride,
                            base + dim.range(lo + 1, len - 1) * dim.stride,
                        )
                    };
                    table.prob[k] = table.prob[a] + table.prob[b];
                    let (ca, cb) = (table.entries[a].class, table.entries[b].class);
                    if ca == cb && ca != MIXED {
                        table.entries[k].class = ca;
                    } else {
                        let (cost, nodes, _) = table.best_split(k, &r);
                        table.entries[k] = Entry {
                            cost: table.prob[k] + cost,
                            nodes,
                            class: MIXED,
                        };
                    }
                }
            }
            for (d, ri) in r.iter_mut().enumerate() {
                *ri += 1;
                if *ri < table.dims[d].lo.len() {
                    break;
                }
                *ri = 0;
            }
        }
        table
    }

    /// The best split of the mixed region `k` (ranges `r`): the children's total cost, the
    /// comparisons including this one, and (dimension, length of the left range minus one).
    fn best_split(&self, k: usize, r: &[usize]) -> (f64, u32, (usize, u32)) {
        let mut best = (f64::INFINITY, u32::MAX, (0, 0));
        for (d, dim) in self.dims.iter().enumerate() {
            let (lo, len) = (dim.lo[r[d]], dim.len[r[d]]);
            let base = k - r[d] * dim.stride;
            let first_left = base + dim.range(lo, 0) * dim.stride;
            for j in 0..len {
                let left = &self.entries[first_left + j as usize * dim.stride];
                // The left part only grows with j, and a region costs (and needs) at least as
                // much as any part of it: once the left part alone is too expensive (or too
                // large), so is every later split.
                if (!self.size_first && left.cost > best.0 + TIE) || (self.size_first && left.nodes >= best.1) {
                    break;
                }
                let right = &self.entries[base + dim.range(lo + j + 1, len - 1 - j) * dim.stride];
                let cost = left.cost + right.cost;
                let nodes = 1 + left.nodes + right.nodes;
                let better = if self.size_first {
                    nodes < best.1 || (nodes == best.1 && cost < best.0 - TIE)
                } else {
                    cost < best.0 - TIE || (cost <= best.0 + TIE && nodes < best.1)
                };
                if better {
                    best = (cost, nodes, (d, j));
                }
            }
        }
        best
    }

    /// The tree of the best splits from the whole grid down, and its expected cost.
    fn tree(&self, grid: &Grid<'_, L>) -> (Ir<L>, f64) {
        struct Pending {
            k: usize,
            r: Vec<usize>,
            /// (feature, cut, left, right) for a split.
            split: Option<(usize, usize, usize, usize)>,
        }
        let root_r: Vec<usize> = self.dims.iter().map(|d| d.lo.len() - 1).collect();
        let root_k = self.prob.len() - 1;
        let mut pending = vec![Pending {
            k: root_k,
            r: root_r,
            split: None,
        }];
        let mut stack = vec![0];
        while let Some(i) = stack.pop() {
            let (k, r) = (pending[i].k, pending[i].r.clone());
            if self.entries[k].class != MIXED {
                continue;
            }
            let (_, _, (d, j)) = self.best_split(k, &r);
            let dim = &self.dims[d];
            let (lo, len) = (dim.lo[r[d]], dim.len[r[d]]);
            let base = k - r[d] * dim.stride;
            let mut child = |range: usize| {
                let mut rc = r.clone();
                rc[d] = range;
                pending.push(Pending {
                    k: base + range * dim.stride,
                    r: rc,
                    split: None,
                });
                pending.len() - 1
            };
            let left = child(dim.range(lo, j));
            let right = child(dim.range(lo + j + 1, len - 1 - j));
            pending[i].split = Some((dim.feature, (lo + j) as usize, left, right));
            stack.push(right);
            stack.push(left);
        }
        // Children come after their parent: build from the back.
        let mut asm = Assembler::new(pending.len());
        let mut built = vec![0usize; pending.len()];
        for (i, p) in pending.iter().enumerate().rev() {
            built[i] = match p.split {
                Some((f, c, left, right)) => {
                    let cut = grid.cuts[f][c];
                    asm.split(f, cut.test, cut.threshold, built[left], built[right])
                }
                None => {
                    let value = self.values[self.entries[p.k].class as usize].clone();
                    asm.leaf(value, self.sources(grid, &p.r))
                }
            };
        }
        (asm.finish(built[0]), self.entries[root_k].cost)
    }

    /// The tree nodes of every piece that shares a cell with the region `r`, in order.
    fn sources(&self, grid: &Grid<'_, L>, r: &[usize]) -> Vec<usize> {
        let lo: Vec<u32> = self.dims.iter().zip(r).map(|(d, &ri)| d.lo[ri]).collect();
        let hi: Vec<u32> = self.dims.iter().zip(r).map(|(d, &ri)| d.lo[ri] + d.len[ri]).collect();
        let mut pieces = Vec::new();
        for_each_cell(&lo, &hi, |at| {
            let cell: usize = self.dims.iter().zip(at).map(|(d, i)| *i as usize * d.cell_stride).sum();
            pieces.push(self.cell_piece[cell]);
        });
        pieces.sort_unstable();
        pieces.dedup();
        let mut sources: Vec<usize> = pieces
            .iter()
            .flat_map(|p| match &grid.ir.nodes[grid.pieces[*p as usize].leaf] {
                IrNode::Leaf { sources, .. } => sources.clone(),
                IrNode::Split { .. } => Vec::new(),
            })
            .collect();
        sources.sort_unstable();
        sources.dedup();
        sources
    }
}

/// A region's best tree: expected cost, comparisons, and output ([`MIXED`] if more than one).
#[derive(Clone, Copy, Debug)]
struct Entry {
    cost: f64,
    nodes: u32,
    class: u32,
}

/// Calls `f` with every index vector between `lo` and `hi` (inclusive, per coordinate).
fn for_each_cell(lo: &[u32], hi: &[u32], mut f: impl FnMut(&[u32])) {
    let mut at = lo.to_vec();
    loop {
        f(&at);
        let mut d = 0;
        loop {
            if d == at.len() {
                return;
            }
            if at[d] < hi[d] {
                at[d] += 1;
                break;
            }
            at[d] = lo[d];
            d += 1;
        }
    }
}

/// Why a function has the layout it has.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Chosen {
    /// The trained shape, as asked (or the function makes no comparison at all).
    Trained,
    /// The tree the search found (min-expected or min-size, as asked).
    Relaid,
    /// The trained shape, since no tree is better by the layout's measure (min-expected: fewer
    /// expected comparisons, or as many with fewer comparisons in all; min-size: fewer
    /// comparisons, or as many with fewer expected).
    TrainedIsBest,
    /// The trained shape: a search was asked, but no observation bounds are known.
    NoModel,
    /// The trained shape: the search would tabulate this many regions, or evaluate too many splits.
    TooLarge(f64),
}

/// A function's layout, for the header.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LayoutInfo {
    pub chosen: Chosen,
    /// Expected comparisons per call of the emitted code, when there is an input model.
    pub expected: Option<f64>,
    /// The trained shape's counts.
    pub trained: Stats,
    /// The trained shape's expected comparisons per call.
    pub trained_expected: Option<f64>,
}

/// Applies `layout` to the trained structure `ir`.
pub(crate) fn arrange<L: Clone + Eq + Hash>(
    ir: Ir<L>,
    obs_dim: usize,
    layout: Layout,
    model: Option<&InputModel<'_>>,
) -> (Ir<L>, LayoutInfo) {
    let mut info = LayoutInfo {
        chosen: Chosen::Trained,
        expected: None,
        trained: ir.stats,
        trained_expected: None,
    };
    let Some(model) = model else {
        if layout != Layout::Trained && ir.stats.comparisons > 0 {
            info.chosen = Chosen::NoModel;
        }
        return (ir, info);
    };
    let found = {
        let grid = Grid::new(&ir, obs_dim, model);
        info.trained_expected = Some(grid.expected_cost());
        info.expected = info.trained_expected;
        if layout == Layout::Trained || ir.stats.comparisons == 0 {
            None
        } else {
            Some(grid.search(layout == Layout::MinSize))
        }
    };
    match found {
        None => (ir, info),
        Some(Search::TooLarge(regions)) => {
            info.chosen = Chosen::TooLarge(regions);
            (ir, info)
        }
        Some(Search::Found(relaid, cost)) => {
            let trained_cost = info.trained_expected.unwrap_or(f64::INFINITY);
            let (trained_n, relaid_n) = (ir.stats.comparisons, relaid.stats.comparisons);
            let trained_is_best = if layout == Layout::MinSize {
                trained_n < relaid_n || (trained_n == relaid_n && trained_cost <= cost + 1e-9)
            } else {
                trained_cost <= cost + 1e-9 && trained_n <= relaid_n
            };
            if trained_is_best {
                info.chosen = Chosen::TrainedIsBest;
                return (ir, info);
            }
            info.chosen = Chosen::Relaid;
            info.expected = Some(cost);
            (relaid, info)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{decide_f32, decide_fixed};
    use crate::synth::{RandomTree, SplitMix64, random_tree};
    use dtpo_core::fixed::FixedPoint;
    use dtpo_core::format::TreeDocument;
    use dtpo_core::tree::{Leaf, Node, TreePolicy};

    /// The output `ir` gives when `goes_left(feature, test)` decides each split.
    fn eval<L: Clone>(ir: &Ir<L>, goes_left: impl Fn(usize, Test) -> bool) -> L {
        let mut i = ir.root;
        loop {
            match &ir.nodes[i] {
                IrNode::Leaf { value, .. } => return value.clone(),
                IrNode::Split {
                    feature,
                    test,
                    left,
                    right,
                    ..
                } => i = if goes_left(*feature, *test) { *left } else { *right },
            }
        }
    }

    fn f32_test(obs: &[f32]) -> impl Fn(usize, Test) -> bool + '_ {
        move |f, test| match test {
            Test::F32Le(t) => obs[f] <= t,
            _ => unreachable!(),
        }
    }

    fn i32_test(obs: &[i32]) -> impl Fn(usize, Test) -> bool + '_ {
        move |f, test| match test {
            Test::I32Le(t) => obs[f] <= t,
            Test::I32EqMin => obs[f] == i32::MIN,
            Test::F32Le(_) => unreachable!(),
        }
    }

    /// The structure as text, to compare two of them.
    fn shape<L: std::fmt::Debug>(ir: &Ir<L>) -> String {
        let mut out = String::new();
        let mut stack = vec![ir.root];
        while let Some(i) = stack.pop() {
            match &ir.nodes[i] {
                IrNode::Leaf { value, sources } => out.push_str(&format!("{value:?}{sources:?} ")),
                IrNode::Split {
                    feature,
                    test,
                    left,
                    right,
                    ..
                } => {
                    out.push_str(&format!("{feature}:{test:?} "));
                    stack.push(*right);
                    stack.push(*left);
                }
            }
        }
        out
    }

    fn next_up(x: f32) -> f32 {
        x.next_up()
    }

    fn mean_bits(doc: &TreeDocument) -> impl Fn(usize) -> Vec<u32> + '_ {
        |l| match doc.tree.leaf_by_id(l) {
            Some(Leaf::Continuous { mean, .. }) => mean.iter().map(|x| x.to_bits()).collect(),
            _ => unreachable!(),
        }
    }

    /// Small random trees the search re-lays: few features, repeated and signed-zero
    /// thresholds, few distinct outputs (so that equal-output leaves are common).
    fn small_tree(seed: u64, fixed: Option<FixedPoint>) -> TreeDocument {
        let mut rng = SplitMix64::new(seed ^ 0x5eed);
        let obs_dim = 1 + rng.below(3);
        // At most 64 leaves; with three features, few enough for the search's limits.
        let leaves = 2 + rng.below(if obs_dim == 3 { 30 } else { 63 });
        random_tree(&RandomTree {
            seed,
            leaves,
            obs_dim,
            act_dim: 1,
            discrete: None,
            fixed,
            range: 4.0,
            distinct_outputs: 2 + rng.below(5),
            samples: seed.is_multiple_of(3),
        })
    }

    /// Bounds narrower than the thresholds' range on some features, so that some cells have
    /// no probability at all.
    fn bounds(obs_dim: usize) -> Vec<(f32, f32)> {
        (0..obs_dim)
            .map(|f| if f == 0 { (-2.5, 3.0) } else { (-4.0, 4.0) })
            .collect()
    }

    fn model<'a>(doc: &'a TreeDocument, bounds: &'a [(f32, f32)]) -> InputModel<'a> {
        InputModel {
            bounds,
            samples: doc.samples.as_deref(),
        }
    }

    /// Per feature, every threshold and its neighbours, and the special values.
    fn probe_values(doc: &TreeDocument) -> Vec<Vec<f32>> {
        let mut probes = vec![
            vec![
                0.0,
                -0.0,
                f32::NAN,
                -f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::MAX,
                f32::MIN
            ];
            doc.features.len()
        ];
        for node in doc.tree.nodes() {
            if let Node::Split { feature, threshold, .. } = *node {
                probes[feature as usize].extend([threshold, next_up(threshold), threshold.next_down()]);
            }
        }
        probes
    }

    #[test]
    fn relaid_f32_trees_decide_as_the_interpreter_everywhere() {
        let (mut changed, mut smaller) = (0, 0);
        for (seed, size_first) in (0..80).flat_map(|s| [(s, false), (s, true)]) {
            let doc = small_tree(seed, None);
            let b = bounds(doc.features.len());
            let trained = Ir::build(doc.tree.nodes(), mean_bits(&doc), decide_f32);
            let grid = Grid::new(&trained, doc.features.len(), &model(&doc, &b));
            let Search::Found(relaid, cost) = grid.search(size_first) else {
                panic!("seed {seed}: too large")
            };
            let want = |obs: &[f32]| mean_bits(&doc)(doc.tree.leaf_id(obs).unwrap());
            // Every cell of the interval product, through a real input: each threshold is in
            // its interval, +inf and NaN in the top one.
            let reps: Vec<Vec<f32>> = grid
                .cuts
                .iter()
                .map(|c| c.iter().map(|c| c.threshold).chain([f32::INFINITY, f32::NAN]).collect())
                .collect();
            let mut at = vec![0usize; reps.len()];
            'cells: loop {
                let obs: Vec<f32> = at.iter().zip(&reps).map(|(i, r)| r[*i]).collect();
                assert_eq!(eval(&relaid, f32_test(&obs)), want(&obs), "seed {seed}: cell {obs:?}");
                assert_eq!(eval(&trained, f32_test(&obs)), want(&obs), "seed {seed}: cell {obs:?}");
                for d in 0..at.len() {
                    at[d] += 1;
                    if at[d] < reps[d].len() {
                        continue 'cells;
                    }
                    at[d] = 0;
                }
                break;
            }
            // Threshold neighbours, special values and random inputs, mixed.
            let probes = probe_values(&doc);
            let mut rng = SplitMix64::new(seed);
            for _ in 0..3000 {
                let obs: Vec<f32> = probes
                    .iter()
                    .map(|p| {
                        if rng.below(4) == 0 {
                            rng.uniform(-6.0, 6.0)
                        } else {
                            p[rng.below(p.len())]
                        }
                    })
                    .collect();
                assert_eq!(eval(&relaid, f32_test(&obs)), want(&obs), "seed {seed}: {obs:?}");
            }
            let trained_cost = grid.expected_cost();
            let (n_relaid, n_trained) = (relaid.stats.comparisons, trained.stats.comparisons);
            if size_first {
                // Min-size: never more comparisons, and as few expected as any tree that small.
                assert!(
                    n_relaid <= n_trained,
                    "seed {seed}: {n_relaid} > {n_trained} comparisons"
                );
                if n_relaid == n_trained {
                    assert!(cost <= trained_cost + 1e-9, "seed {seed}: {cost} > {trained_cost}");
                } else {
                    smaller += 1;
                }
                continue;
            }
            assert!(cost <= trained_cost + 1e-9, "seed {seed}: {cost} > {trained_cost}");
            if doc.samples.is_none() {
                // Under the uniform model the relaid tree's own pieces give the same expectation.
                let own = Grid::new(&relaid, doc.features.len(), &model(&doc, &b)).expected_cost();
                assert!((own - cost).abs() < 1e-9, "seed {seed}: {own} vs {cost}");
            }
            if shape(&relaid) != shape(&trained) {
                changed += 1;
            }
        }
        assert!(changed >= 40, "only {changed} of 80 trees re-laid");
        assert!(smaller >= 1, "min-size never found fewer comparisons than trained");
    }

    #[test]
    fn relaid_fixed_point_trees_decide_as_the_integer_evaluation() {
        let mut changed = 0;
        for seed in 0..60 {
            // Q3.28 puts thresholds beyond ±8 outside the integer range; Q23.8 merges nearby ones.
            let fp = FixedPoint::new([8, 16, 28][seed as usize % 3]).unwrap();
            let doc = small_tree(seed + 1000, Some(fp));
            let b = bounds(doc.features.len());
            let value = |l: usize| match doc.tree.leaf_by_id(l) {
                Some(Leaf::Continuous { mean, .. }) => mean.iter().map(|x| fp.quantize(*x)).collect::<Vec<i32>>(),
                _ => unreachable!(),
            };
            let trained = Ir::build(doc.tree.nodes(), value, decide_fixed(fp));
            let grid = Grid::new(&trained, doc.features.len(), &model(&doc, &b));
            let Search::Found(relaid, cost) = grid.search(false) else {
                panic!("seed {seed}: too large")
            };
            assert!(cost <= grid.expected_cost() + 1e-9, "seed {seed}");
            let mut probes: Vec<Vec<i32>> = vec![vec![i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX]; doc.features.len()];
            for node in doc.tree.nodes() {
                if let Node::Split { feature, threshold, .. } = *node {
                    let t = fp.threshold(threshold).clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
                    probes[feature as usize].extend([t, t.saturating_add(1), t.saturating_sub(1)]);
                }
            }
            let mut rng = SplitMix64::new(seed);
            for _ in 0..3000 {
                let obs: Vec<i32> = probes
                    .iter()
                    .map(|p| {
                        if rng.below(4) == 0 {
                            rng.next_u64() as i32
                        } else {
                            p[rng.below(p.len())]
                        }
                    })
                    .collect();
                let want = value(doc.tree.leaf_id_fixed(&obs, fp).unwrap());
                assert_eq!(eval(&relaid, i32_test(&obs)), want, "seed {seed}: {obs:?}");
            }
            if shape(&relaid) != shape(&trained) {
                changed += 1;
            }
        }
        assert!(changed >= 30, "only {changed} of 60 trees re-laid");
    }

    #[test]
    fn the_search_is_deterministic() {
        for seed in 0..10 {
            let doc = small_tree(seed, None);
            let b = bounds(doc.features.len());
            let run = || {
                let trained = Ir::build(doc.tree.nodes(), mean_bits(&doc), decide_f32);
                match Grid::new(&trained, doc.features.len(), &model(&doc, &b)).search(false) {
                    Search::Found(ir, cost) => (shape(&ir), cost.to_bits()),
                    Search::TooLarge(_) => unreachable!(),
                }
            };
            assert_eq!(run(), run());
        }
    }

    const fn split(feature: u32, threshold: f32, left: u32, right: u32) -> Node {
        Node::split(feature, threshold, left, right)
    }

    /// x <= 0 ? A : x <= 1 ? B : x <= 2 ? C : D, with samples per leaf.
    fn comb(samples: [u64; 4]) -> TreeDocument {
        let nodes = vec![
            split(0, 0.0, 1, 2),
            Node::Leaf { leaf: 0 },
            split(0, 1.0, 3, 4),
            Node::Leaf { leaf: 1 },
            split(0, 2.0, 5, 6),
            Node::Leaf { leaf: 2 },
            Node::Leaf { leaf: 3 },
        ];
        let params: Vec<f32> = (0..4).flat_map(|l| [l as f32 * 0.5 - 1.0, 0.1]).collect();
        let tree = TreePolicy::new(1, LeafKind::Continuous { dim: 1 }, nodes, params).unwrap();
        let action = TreeActions::Continuous {
            low: vec![-2.0],
            high: vec![2.0],
        };
        let mut doc = TreeDocument::new("Comb-v0", &["x"], action, tree);
        let [a, b, c, d] = samples;
        doc.samples = Some(vec![a + b + c + d, a, b + c + d, b, c + d, c, d]);
        doc
    }

    use dtpo_core::format::TreeActions;
    use dtpo_core::tree::LeafKind;

    #[test]
    fn a_comb_becomes_balanced_or_follows_the_samples() {
        let doc = comb([1, 1, 1, 1]);
        let trained = Ir::build(doc.tree.nodes(), mean_bits(&doc), decide_f32);
        // Four intervals of width 1 in [-1, 3]: the comb costs 1 + 3/4 + 2/4, balanced 2.
        let b = [(-1.0f32, 3.0f32)];
        let uniform = InputModel {
            bounds: &b,
            samples: None,
        };
        let grid = Grid::new(&trained, 1, &uniform);
        assert!((grid.expected_cost() - 2.25).abs() < 1e-12);
        let Search::Found(relaid, cost) = grid.search(false) else {
            panic!()
        };
        assert!((cost - 2.0).abs() < 1e-12, "{cost}");
        assert!(matches!(relaid.nodes[relaid.root], IrNode::Split { threshold, .. } if threshold == 1.0));
        // Nearly all samples in the last leaf: test for it first (x <= 2 at the root, 1 + 0.03·2 + …).
        let doc = comb([1, 1, 1, 97]);
        let (trained, b) = (
            Ir::build(doc.tree.nodes(), mean_bits(&doc), decide_f32),
            [(-1.0f32, 3.0f32)],
        );
        let weighted = InputModel {
            bounds: &b,
            samples: doc.samples.as_deref(),
        };
        let grid = Grid::new(&trained, 1, &weighted);
        assert!((grid.expected_cost() - (1.0 + 0.99 + 0.98)).abs() < 1e-12);
        let Search::Found(relaid, cost) = grid.search(false) else {
            panic!()
        };
        assert!((cost - (1.0 + 0.03 + 0.02)).abs() < 1e-12, "{cost}");
        assert!(matches!(relaid.nodes[relaid.root], IrNode::Split { threshold, .. } if threshold == 2.0));
    }

    #[test]
    fn large_trees_are_not_searched() {
        let doc = random_tree(&RandomTree {
            seed: 3,
            leaves: 4096,
            obs_dim: 4,
            ..RandomTree::default()
        });
        let trained = Ir::build(doc.tree.nodes(), mean_bits(&doc), decide_f32);
        let b = vec![(-8.0f32, 8.0f32); 4];
        let grid = Grid::new(&trained, 4, &model(&doc, &b));
        assert!(matches!(grid.search(false), Search::TooLarge(r) if r > MAX_REGIONS as f64));
        assert!(grid.expected_cost() > 1.0);
    }
}
