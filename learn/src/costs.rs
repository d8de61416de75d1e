//! A training batch's costs on the autodiff tape, as a method's loss reads them
//! ([`BatchCosts`]): the network's per-state costs of every row, and the trajectory costs of
//! the demonstrations, the contrast samples, the perturbed copies and the alternatives as
//! separate taped tensors.
//!
//! dfdx 0.13's CPU `slice` backward ASSIGNS the output's gradient into the input's instead of
//! adding it, so two slices over the same rows silently lose a gradient. None is used here:
//! each part is its own operation, whose backward step ADDS its gradient into the rows it
//! reads (every waypoint of a row receiving its trajectory's gradient). A part asked for twice,
//! or a row reached both through a part and through [`BatchCosts::state_costs`], receives every
//! gradient. Each part carries a tape of its own, so a part the loss does not use adds
//! nothing; the trainer joins the network's tape to the loss's after the method returns.

use crate::loss::StateCosts;
use dfdx::prelude::*;
use mirl_sim::state::WAYPOINTS;

/// Per-trajectory costs (n,) on the tape.
pub type TrajectoryCosts = Tensor<(usize,), f32, Cpu, OwnedTape<f32, Cpu>>;

/// Untaped per-state costs (rows, 21), with the id of the network's output.
type Untaped = Tensor<(usize, Const<WAYPOINTS>), f32, Cpu>;

/// A batch's costs as the network computed them: rows `0..demos` are the demonstrations, the
/// next `samples` rows the contrast samples, then `copies` perturbed copies of the
/// demonstrations (the repeats of each demonstration consecutive), then `alternatives`
/// contrast trajectories under the demonstrations' instructions (each demonstration's
/// consecutive). Every tensor it hands out
/// has the network's output as its source: its gradient reaches the parameters.
#[derive(Clone, Debug)]
pub struct BatchCosts {
    states: Untaped,
    values: Vec<f32>,
    demos: usize,
    samples: usize,
    copies: usize,
    alternatives: usize,
}

/// Rows of a batch: demonstrations, contrast samples, perturbed copies, alternatives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchLayout {
    /// Demonstrations.
    pub demos: usize,
    /// Contrast samples.
    pub samples: usize,
    /// Perturbed copies.
    pub copies: usize,
    /// Alternatives under the demonstrations' instructions.
    pub alternatives: usize,
}

impl BatchCosts {
    /// The costs of `states` (untaped, (rows, 21)) laid out as `layout` says.
    pub fn new(states: Untaped, layout: BatchLayout) -> Self {
        let BatchLayout {
            demos,
            samples,
            copies,
            alternatives,
        } = layout;
        assert_eq!(
            states.shape().0,
            demos + samples + copies + alternatives,
            "the layout covers every row"
        );
        let values = states.as_vec();
        BatchCosts {
            states,
            values,
            demos,
            samples,
            copies,
            alternatives,
        }
    }

    /// Demonstrations in the batch.
    pub fn demo_count(&self) -> usize {
        self.demos
    }

    /// Contrast samples in the batch.
    pub fn sample_count(&self) -> usize {
        self.samples
    }

    /// Perturbed copies in the batch.
    pub fn copy_count(&self) -> usize {
        self.copies
    }

    /// Alternatives in the batch.
    pub fn alternative_count(&self) -> usize {
        self.alternatives
    }

    /// The per-state costs of every row, row-major (rows x 21), as plain numbers.
    pub fn state_values(&self) -> &[f32] {
        &self.values
    }

    /// The per-state costs of every row on a tape of their own: a loss written per state (the
    /// paper's masking loss, or a hand-derived loss through [`crate::loss::loss_op`]) reads
    /// them; its backward adds into the network's output.
    pub fn state_costs(&self) -> StateCosts {
        self.states.retaped::<OwnedTape<f32, Cpu>>()
    }

    /// The demonstrations' trajectory costs (sum over the 21 waypoints).
    pub fn demos(&self) -> TrajectoryCosts {
        self.part(0, self.demos)
    }

    /// The contrast samples' trajectory costs.
    pub fn samples(&self) -> TrajectoryCosts {
        self.part(self.demos, self.samples)
    }

    /// The perturbed copies' trajectory costs (copy `r` of demonstration `d` at
    /// `d * repeats + r`).
    pub fn copies(&self) -> TrajectoryCosts {
        self.part(self.demos + self.samples, self.copies)
    }

    /// The alternatives' trajectory costs (alternative `r` of demonstration `d` at
    /// `d * n + r`, `n` alternatives per demonstration).
    pub fn alternatives(&self) -> TrajectoryCosts {
        self.part(self.demos + self.samples + self.copies, self.alternatives)
    }

    /// Trajectory costs of rows `first..first + n`, an operation whose backward adds each
    /// trajectory's gradient into every waypoint of its row.
    fn part(&self, first: usize, n: usize) -> TrajectoryCosts {
        let dev = self.states.device().clone();
        let sums: Vec<f32> = self.values[first * WAYPOINTS..(first + n) * WAYPOINTS]
            .chunks_exact(WAYPOINTS)
            .map(|r| r.iter().sum())
            .collect();
        let out = dev.tensor_from_vec(sums, (n,));
        let mut tape = OwnedTape::<f32, Cpu>::default();
        let source = self.states.ghost();
        let out_ghost = out.ghost();
        tape.add_backward_op(move |grads| {
            grads.try_alloc_for(&out_ghost)?;
            let go = grads.get(&out_ghost).as_vec();
            let g = grads.get_or_alloc_mut(&source)?;
            for (k, gk) in go.iter().enumerate() {
                let row = (first + k) * WAYPOINTS;
                for v in &mut g[row..row + WAYPOINTS] {
                    *v += gk;
                }
            }
            Ok(())
        });
        out.put_tape(tape)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every part accumulates: a part asked for twice, a row reached through a part and the
    /// per-state costs, and a part scaled, each add their gradient into the rows they read.
    #[test]
    fn a_row_used_twice_receives_both_gradients() {
        let dev = Cpu::default();
        let rows = 2 + 1 + 1 + 2;
        let values: Vec<f32> = (0..rows * WAYPOINTS).map(|k| k as f32 * 0.01).collect();
        let states: Untaped = dev.tensor_from_vec(values, (rows, Const::<WAYPOINTS>));
        let costs = BatchCosts::new(
            states.clone(),
            BatchLayout {
                demos: 2,
                samples: 1,
                copies: 1,
                alternatives: 2,
            },
        );
        let twice = costs.demos().sum::<(), _>() + costs.demos().sum::<(), _>();
        let scaled = (costs.copies() * 5.0).sum::<(), _>();
        let everywhere = costs.state_costs().sum::<(), _>();
        let minus = (costs.alternatives() * -1.0).sum::<(), _>();
        let grads = (twice + scaled + everywhere + minus).backward();
        let g = grads.get(&states).as_vec();
        // Per row: demos 2 + 1, the sample 1, the copy 5 + 1, the alternatives -1 + 1.
        let expected = [3.0, 3.0, 1.0, 6.0, 0.0, 0.0];
        for (r, want) in expected.iter().enumerate() {
            for t in 0..WAYPOINTS {
                assert_eq!(g[r * WAYPOINTS + t], *want, "row {r}, waypoint {t}");
            }
        }
        // The parts' values are the trajectory sums of their rows.
        let sum = |r: usize| -> f32 {
            costs.state_values()[r * WAYPOINTS..(r + 1) * WAYPOINTS]
                .iter()
                .sum()
        };
        assert_eq!(costs.demos().as_vec(), vec![sum(0), sum(1)]);
        assert_eq!(costs.alternatives().as_vec(), vec![sum(4), sum(5)]);
    }
}
