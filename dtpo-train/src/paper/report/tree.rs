//! Figure 7: a decision tree drawn with plotters as boxes and lines (no Graphviz needed).
//!
//! Layout: leaves get consecutive slots from left to right; a split sits at the mean x of its two
//! children, one row per depth. Two nodes of one row are then at least 1.5 slots apart (a leaf and
//! a split) or 2 (two splits), so boxes at most 0.9 slot (leaves) or 1.8 slots (splits) wide
//! never overlap; the slot width is chosen from the widest text.

use super::plots::{Figure, GREY, SANS, register_font, text_size};
use crate::sim::policy::Policy;
use anyhow::{Result, anyhow};
use dtpo_core::format::TreeDocument;
use dtpo_core::tree::{Leaf, Node};
use plotters::coord::Shift;
use plotters::prelude::*;

const FONT_PX: u32 = 13;
const LINE_PX: i32 = 16;
const ROW_PX: i32 = 86;
const MARGIN: i32 = 30;
const TITLE_PX: i32 = 60;

#[derive(Clone, Debug)]
struct DrawNode {
    /// Centre x in slots.
    slot: f64,
    depth: usize,
    lines: Vec<String>,
    fill: RGBColor,
    leaf: bool,
}

/// A tree ready to draw.
#[derive(Clone, Debug)]
pub(crate) struct TreeFigure {
    title: String,
    nodes: Vec<DrawNode>,
    /// (parent, child, is the left child).
    edges: Vec<(usize, usize, bool)>,
    slot_px: f64,
    depth: usize,
    notes: Vec<String>,
}

/// White for 0 torque, blue towards `-high`, red towards `+high`.
fn torque_color(t: f64, high: f64) -> RGBColor {
    let a = (t.abs() / high.max(1e-9)).clamp(0.0, 1.0) * 0.75;
    let target = if t < 0.0 {
        (0x01, 0x73, 0xb2)
    } else {
        (0xd5, 0x5e, 0x00)
    };
    let mix = |w: u8| (255.0 + (f64::from(w) - 255.0) * a).round() as u8;
    RGBColor(mix(target.0), mix(target.1), mix(target.2))
}

fn share(doc: &TreeDocument, node: usize) -> Option<String> {
    let s = doc.samples.as_ref()?;
    let root = *s.first()?;
    (root > 0).then(|| {
        format!(
            "{:.1} %",
            100.0 * s.get(node).copied().unwrap_or(0) as f64 / root as f64
        )
    })
}

fn leaf_lines(doc: &TreeDocument, policy: &Policy, node: usize, leaf: u32) -> (Vec<String>, f64) {
    let mut lines = Vec::new();
    let mut torque = 0.0;
    match (doc.tree.leaf_by_id(leaf as usize), policy) {
        (Some(Leaf::Continuous { mean, std }), _) => {
            torque = f64::from(mean.first().copied().unwrap_or(0.0));
            lines.push(format!("τ = {torque:.3}"));
            lines.push(format!("σ = {:.3}", std.first().copied().unwrap_or(0.0)));
        }
        (Some(Leaf::Discrete { action, probs }), Policy::Discrete { commands, .. }) => {
            torque = f64::from(commands.get(action).and_then(|c| c.first()).copied().unwrap_or(0.0));
            lines.push(format!("τ = {torque:.3}"));
            lines.push(format!("p = {:.2}", probs.get(action).copied().unwrap_or(0.0)));
        }
        _ => lines.push("?".into()),
    }
    lines.extend(share(doc, node));
    (lines, torque)
}

impl TreeFigure {
    /// Lays out `doc`'s tree.
    pub(crate) fn new(doc: &TreeDocument, policy: &Policy, title: String, mut notes: Vec<String>) -> Result<Self> {
        register_font()?;
        let tree = doc.tree.nodes();
        if tree.is_empty() {
            return Err(anyhow!("the tree has no nodes"));
        }
        let high = match policy {
            Policy::Continuous { low, high, .. } => {
                low.iter().chain(high).map(|t| f64::from(t.abs())).fold(1e-9, f64::max)
            }
            Policy::Discrete { commands, .. } => commands
                .iter()
                .flatten()
                .map(|t| f64::from(t.abs()))
                .fold(1e-9, f64::max),
        };
        let feature = |f: u32| {
            doc.features
                .get(f as usize)
                .cloned()
                .unwrap_or_else(|| format!("x[{f}]"))
        };
        let mut nodes: Vec<Option<DrawNode>> = vec![None; tree.len()];
        let mut edges = Vec::new();
        let mut next_slot = 0.0;
        // Iterative post-order walk (children before parents) so deep trees cannot overflow the stack.
        let mut stack = vec![(0usize, 0usize, false)];
        while let Some((i, depth, expanded)) = stack.pop() {
            match tree.get(i) {
                Some(Node::Split {
                    feature: f,
                    threshold,
                    left,
                    right,
                }) => {
                    let (l, r) = (*left as usize, *right as usize);
                    if !expanded {
                        stack.push((i, depth, true));
                        stack.push((r, depth + 1, false));
                        stack.push((l, depth + 1, false));
                        continue;
                    }
                    let slot = |c: usize| nodes.get(c).and_then(|n| n.as_ref()).map(|n| n.slot);
                    let (Some(ls), Some(rs)) = (slot(l), slot(r)) else {
                        return Err(anyhow!("node {i}: child missing"));
                    };
                    let mut lines = vec![format!("{} ≤ {}", feature(*f), short(*threshold))];
                    lines.extend(share(doc, i));
                    nodes[i] = Some(DrawNode {
                        slot: (ls + rs) / 2.0,
                        depth,
                        lines,
                        fill: RGBColor(0xf2, 0xf2, 0xf2),
                        leaf: false,
                    });
                    edges.push((i, l, true));
                    edges.push((i, r, false));
                }
                Some(Node::Leaf { leaf }) => {
                    let (lines, torque) = leaf_lines(doc, policy, i, *leaf);
                    nodes[i] = Some(DrawNode {
                        slot: next_slot,
                        depth,
                        lines,
                        fill: torque_color(torque, high),
                        leaf: true,
                    });
                    next_slot += 1.0;
                }
                None => return Err(anyhow!("node {i}: out of range")),
            }
        }
        let nodes: Vec<DrawNode> = nodes.into_iter().flatten().collect::<Vec<_>>();
        if nodes.len() != tree.len() {
            return Err(anyhow!("the tree is not connected"));
        }
        let widest = |leaf: bool| {
            nodes
                .iter()
                .filter(|n| n.leaf == leaf)
                .flat_map(|n| n.lines.iter().map(|l| text_size(l, FONT_PX).0))
                .max()
                .unwrap_or(0) as f64
                + 12.0
        };
        let slot_px = (widest(true) / 0.9).max(widest(false) / 1.8).clamp(60.0, 220.0);
        let depth = nodes.iter().map(|n| n.depth).max().unwrap_or(0);
        notes.insert(
            0,
            "Left branch: the condition holds; right branch: it does not (or NaN). Leaf colour: torque τ \
             (blue negative, red positive, white 0). %: share of the last fit's training samples reaching the node."
                .into(),
        );
        Ok(TreeFigure {
            title,
            nodes,
            edges,
            slot_px,
            depth,
            notes,
        })
    }

    fn center(&self, i: usize) -> (i32, i32) {
        let n = &self.nodes[i];
        (
            MARGIN + ((n.slot + 0.5) * self.slot_px) as i32,
            TITLE_PX + n.depth as i32 * ROW_PX,
        )
    }

    fn note_px(&self) -> i32 {
        14 + 19 * self.notes.len() as i32
    }

    fn box_height(n: &DrawNode) -> i32 {
        LINE_PX * n.lines.len() as i32 + 8
    }
}

/// A threshold with 4 decimals (3 significant digits when tiny) (the full value is in the rules listing).
fn short(t: f32) -> String {
    let t = f64::from(t);
    if t.abs() >= 100.0 {
        format!("{t:.1}")
    } else if t != 0.0 && t.abs() < 0.001 {
        format!("{t:.2e}")
    } else {
        format!("{t:.4}")
    }
}

impl Figure for TreeFigure {
    fn size(&self) -> (u32, u32) {
        let leaves = self.nodes.iter().filter(|n| n.leaf).count() as f64;
        let w = (2.0 * f64::from(MARGIN) + leaves * self.slot_px).max(1000.0) as u32;
        let h = (TITLE_PX + self.depth as i32 * ROW_PX + 70 + self.note_px()) as u32;
        (w, h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |e| anyhow!("plotting the tree: {e:?}");
        let (w, h) = self.size();
        let title = (SANS, 22).into_font().color(&BLACK);
        root.draw(&Text::new(self.title.as_str(), (MARGIN, 16), title))
            .map_err(e)?;
        let half_h = |i: usize| Self::box_height(&self.nodes[i]) / 2;
        for &(p, c, left) in &self.edges {
            let (px, py) = self.center(p);
            let (cx, cy) = self.center(c);
            let color = if left { BLACK.mix(0.55) } else { GREY.mix(0.55) };
            root.draw(&PathElement::new(
                vec![(px, py + half_h(p)), (cx, cy - half_h(c))],
                color.stroke_width(1),
            ))
            .map_err(e)?;
        }
        let font = (SANS, FONT_PX).into_font().color(&BLACK);
        for (i, n) in self.nodes.iter().enumerate() {
            let (cx, cy) = self.center(i);
            let text_w = n.lines.iter().map(|l| text_size(l, FONT_PX).0).max().unwrap_or(0) as i32;
            let half_w = text_w / 2 + 6;
            let hh = Self::box_height(n) / 2;
            root.draw(&Rectangle::new(
                [(cx - half_w, cy - hh), (cx + half_w, cy + hh)],
                n.fill.filled(),
            ))
            .map_err(e)?;
            let border = if n.leaf { BLACK.mix(0.5) } else { BLACK.mix(0.8) };
            root.draw(&Rectangle::new(
                [(cx - half_w, cy - hh), (cx + half_w, cy + hh)],
                border.stroke_width(1),
            ))
            .map_err(e)?;
            for (j, line) in n.lines.iter().enumerate() {
                let style = font.clone().pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Top,
                ));
                root.draw(&Text::new(line.as_str(), (cx, cy - hh + 4 + LINE_PX * j as i32), style))
                    .map_err(e)?;
            }
        }
        let note = (SANS, 14).into_font().color(&GREY);
        for (j, line) in self.notes.iter().enumerate() {
            root.draw(&Text::new(
                line.as_str(),
                (MARGIN, h as i32 - self.note_px() + 8 + 19 * j as i32),
                note.clone(),
            ))
            .map_err(e)?;
        }
        let _ = w;
        Ok(())
    }
}
