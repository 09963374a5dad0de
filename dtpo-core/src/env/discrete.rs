//! The discretized action space of the paper's §4.1: K evenly spaced commands, optionally with an
//! extra zero command, over a one-dimensional box (the trainer discretizes a plant with it).

use heapless::Vec;

/// The most discrete actions an adapter holds (fixed capacity: no allocation).
pub const MAX_DISCRETE_ACTIONS: usize = 256;

/// An action index that is not in the table, or a table that cannot be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InvalidAction {
    /// The index is not below the number of actions.
    OutOfRange {
        /// The index asked for.
        index: usize,
        /// The number of actions.
        n_actions: usize,
    },
    /// K must be in `2..=MAX_DISCRETE_ACTIONS - 1`.
    BadCount(usize),
    /// A bound is not finite or `low > high`.
    BadBounds,
}

impl core::fmt::Display for InvalidAction {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            InvalidAction::OutOfRange { index, n_actions } => {
                write!(f, "action {index} is out of range (there are {n_actions} actions)")
            }
            InvalidAction::BadCount(k) => {
                write!(f, "{k} actions: need between 2 and {}", MAX_DISCRETE_ACTIONS - 1)
            }
            InvalidAction::BadBounds => f.write_str("action bounds must be finite with low <= high"),
        }
    }
}

impl core::error::Error for InvalidAction {}

/// A table from action index to the command (`ACT` values) sent to the plant.
#[derive(Clone, Debug, PartialEq)]
pub struct DiscreteActions<const ACT: usize> {
    commands: Vec<[f32; ACT], MAX_DISCRETE_ACTIONS>,
}

impl DiscreteActions<1> {
    /// `k` commands evenly spaced over `[low, high]`, endpoints included
    /// (`low + i·(high − low)/(k − 1)`, the last one exactly `high`), computed in `f64` and rounded
    /// to `f32`. With `add_zero`, a zero command is inserted in sorted position when the grid lacks
    /// one (even `k` on a symmetric range), giving `k + 1` actions.
    pub fn evenly_spaced(low: f32, high: f32, k: usize, add_zero: bool) -> Result<Self, InvalidAction> {
        if !(2..MAX_DISCRETE_ACTIONS).contains(&k) {
            return Err(InvalidAction::BadCount(k));
        }
        if !(low.is_finite() && high.is_finite() && low <= high) {
            return Err(InvalidAction::BadBounds);
        }
        let (lo, hi) = (f64::from(low), f64::from(high));
        let step = (hi - lo) / (k - 1) as f64;
        let mut commands = Vec::new();
        for i in 0..k {
            let v = if i == k - 1 {
                high
            } else {
                (lo + i as f64 * step) as f32
            };
            if add_zero && v > 0.0 && !commands.iter().any(|c: &[f32; 1]| c[0] == 0.0) {
                commands.push([0.0]).map_err(|_| InvalidAction::BadCount(k + 1))?;
            }
            commands.push([v]).map_err(|_| InvalidAction::BadCount(k))?;
        }
        Ok(DiscreteActions { commands })
    }

    /// The paper's Pendulum torques: `k` evenly spaced in `[-2, 2]`, optionally plus zero.
    pub fn pendulum_torques(k: usize, add_zero: bool) -> Result<Self, InvalidAction> {
        Self::evenly_spaced(-2.0, 2.0, k, add_zero)
    }
}

impl<const ACT: usize> DiscreteActions<ACT> {
    /// A table from explicit commands.
    pub fn from_commands(commands: &[[f32; ACT]]) -> Result<Self, InvalidAction> {
        if commands.is_empty() || commands.len() > MAX_DISCRETE_ACTIONS {
            return Err(InvalidAction::BadCount(commands.len()));
        }
        let mut v = Vec::new();
        for c in commands {
            if c.iter().any(|x| !x.is_finite()) {
                return Err(InvalidAction::BadBounds);
            }
            v.push(*c).map_err(|_| InvalidAction::BadCount(commands.len()))?;
        }
        Ok(DiscreteActions { commands: v })
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.commands.len()
    }

    /// Always false: a table has at least one action.
    pub fn is_empty(&self) -> bool {
        self.commands.is_empty()
    }

    /// The command of action `index`.
    pub fn command(&self, index: usize) -> Result<[f32; ACT], InvalidAction> {
        self.commands.get(index).copied().ok_or(InvalidAction::OutOfRange {
            index,
            n_actions: self.commands.len(),
        })
    }

    /// All commands in index order.
    pub fn commands(&self) -> &[[f32; ACT]] {
        &self.commands
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn torques(k: usize, zero: bool) -> std::vec::Vec<f32> {
        DiscreteActions::pendulum_torques(k, zero)
            .unwrap()
            .commands()
            .iter()
            .map(|c| c[0])
            .collect()
    }

    #[test]
    fn evenly_spaced_matches_the_paper_formula() {
        assert_eq!(torques(2, false), [-2.0, 2.0]);
        assert_eq!(torques(3, false), [-2.0, 0.0, 2.0]);
        assert_eq!(torques(5, false), [-2.0, -1.0, 0.0, 1.0, 2.0]);
        let t4 = torques(4, false);
        assert_eq!(
            t4,
            [-2.0, (-2.0f64 + 4.0 / 3.0) as f32, (-2.0f64 + 8.0 / 3.0) as f32, 2.0]
        );
        for k in [2, 7, 16, 32, 64] {
            let t = torques(k, false);
            assert_eq!(t.len(), k);
            assert!(t.windows(2).all(|w| w[0] < w[1]));
            assert_eq!((t[0], t[k - 1]), (-2.0, 2.0));
        }
    }

    #[test]
    fn extra_zero_is_added_only_when_missing() {
        assert_eq!(torques(4, true).len(), 5);
        assert_eq!(torques(4, true)[2], 0.0);
        assert_eq!(torques(2, true), [-2.0, 0.0, 2.0]);
        assert_eq!(torques(5, true), torques(5, false));
        let t64 = torques(64, true);
        assert_eq!(t64.len(), 65);
        assert!(t64.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn bad_counts_and_indices_are_errors() {
        assert_eq!(
            DiscreteActions::pendulum_torques(1, false),
            Err(InvalidAction::BadCount(1))
        );
        assert!(DiscreteActions::pendulum_torques(MAX_DISCRETE_ACTIONS, false).is_err());
        let d = DiscreteActions::pendulum_torques(3, false).unwrap();
        assert_eq!(d.command(3), Err(InvalidAction::OutOfRange { index: 3, n_actions: 3 }));
        assert_eq!(d.command(2), Ok([2.0]));
    }
}
