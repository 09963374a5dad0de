//! Prints a decision structure as a nested `if … else if … else` chain, the same in Rust and C
//! (the language only changes how a condition and a leaf are spelled). A right child that is a
//! split continues the chain as `else if`, so right-leaning trees stay flat; left children nest.
//!
//! Iterative (an explicit task stack): a tree at the depth limit cannot overflow the generator.

use crate::ir::{Ir, IrNode, Test};

/// How one language spells the parts of a chain.
pub(crate) struct Spelling<'a, L> {
    /// The condition after `if`, e.g. `obs[2] <= -0.4312_f32` or `(obs[2] <= -0x1.b9...p-2f)`.
    pub cond: &'a dyn Fn(usize, Test) -> String,
    /// The comment after the condition's `{`, e.g. the feature name.
    pub cond_comment: &'a dyn Fn(usize, f32) -> String,
    /// The lines of a leaf, given its value and the tree nodes it stands for.
    pub leaf: &'a dyn Fn(&L, &[usize]) -> Vec<String>,
}

enum Task {
    Node { id: usize, depth: usize, continues: bool },
    Line(String),
}

fn indent(depth: usize) -> String {
    "    ".repeat(depth)
}

/// Writes the chain for `ir` at indentation `depth`, one line per element.
pub(crate) fn write_chain<L>(out: &mut String, ir: &Ir<L>, depth: usize, spell: &Spelling<'_, L>) {
    let mut tasks = vec![Task::Node {
        id: ir.root,
        depth,
        continues: false,
    }];
    while let Some(task) = tasks.pop() {
        match task {
            Task::Line(line) => {
                out.push_str(&line);
                out.push('\n');
            }
            Task::Node { id, depth, continues } => match &ir.nodes[id] {
                IrNode::Leaf { value, sources } => {
                    for line in (spell.leaf)(value, sources) {
                        out.push_str(&indent(depth));
                        out.push_str(&line);
                        out.push('\n');
                    }
                }
                IrNode::Split {
                    feature,
                    test,
                    threshold,
                    left,
                    right,
                } => {
                    let ind = indent(depth);
                    let prefix = if continues { "} else " } else { "" };
                    out.push_str(&format!(
                        "{ind}{prefix}if {} {{ // {}\n",
                        (spell.cond)(*feature, *test),
                        (spell.cond_comment)(*feature, *threshold)
                    ));
                    // Pushed in reverse: the left block, then the rest of the chain.
                    if matches!(ir.nodes[*right], IrNode::Split { .. }) {
                        tasks.push(Task::Node {
                            id: *right,
                            depth,
                            continues: true,
                        });
                    } else {
                        tasks.push(Task::Line(format!("{ind}}}")));
                        tasks.push(Task::Node {
                            id: *right,
                            depth: depth + 1,
                            continues: false,
                        });
                        tasks.push(Task::Line(format!("{ind}}} else {{")));
                    }
                    tasks.push(Task::Node {
                        id: *left,
                        depth: depth + 1,
                        continues: false,
                    });
                }
            },
        }
    }
}
