//! The training loss of one mini-batch, computed from the batch's per-state costs with its
//! gradient written out by hand: L_IRL (MaxEnt IRL with importance sampling, pooled or per
//! instruction, in the reference's executed form or the elementwise reading) plus lambda times
//! the implicit masking loss (release or paper form). [`batch_loss`] is the whole loss of a
//! step as plain arithmetic; [`loss_op`] puts it on the dfdx tape as one operation whose
//! backward step ADDS `d loss / d state cost` into the costs' gradient. No dfdx slice, select or
//! broadcast sits between the network's costs and the loss, so nothing can overwrite another
//! term's gradient (dfdx 0.13's CPU `slice` backward assigns instead of adding).
//!
//! Scalar reductions run in f64 on the f32 costs (a few thousand numbers per step); the
//! gradient handed back to the network is f32. Finite-difference tests check the composition.

use dfdx::prelude::*;
use mirl_sim::state::WAYPOINTS;
use serde::{Deserialize, Serialize};

/// How the partition function of L_IRL is estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IrlEstimator {
    /// The release's estimator: one importance-sampled partition pooled over all instructions.
    #[default]
    Pooled,
    /// One partition per instruction, from the batch members that carry it (labelled alternative).
    PerInstruction,
}

/// Which reading of the reference's L_IRL line is computed (see [`crate::loss::irl_loss`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IrlForm {
    /// What the reference trainer executes: `exp(-c)/q` broadcasts a (B, 1) column against a
    /// (B,) vector, so the partition term is `mean_i e^{-c_i} * mean_j 1/q_j` per set and each
    /// member's gradient is weighted by e^{-c_i}. The default.
    #[default]
    Executed,
    /// The elementwise reading of the reference's code, `mean(e^{-c}/q)`: every member the
    /// same gradient weight (labelled alternative; its L_IRL value climbs into the hundreds).
    Elementwise,
}

/// Form of the implicit masking loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskLossForm {
    /// The paper's equation: per state, one irrelevant dimension at a time, U(0,1) noise,
    /// |r(s^(j)) - r(s)| summed over the irrelevant dimensions (one sampled per state and
    /// repeat, scaled by their number: an unbiased estimate).
    Paper,
    /// The release's form: N(0,1) noise on all irrelevant dimensions at once,
    /// |c(perturbed trajectory) - c(trajectory)|. The default: on the smoke scenario the paper's
    /// form at lambda = 10 drove the model to a constant reward.
    #[default]
    Release,
}

/// A taped scalar loss.
pub type Scalar = Tensor<(), f32, Cpu, OwnedTape<f32, Cpu>>;
/// Per-state costs (rows, 21) on the network's tape.
pub type StateCosts = Tensor<(usize, Const<WAYPOINTS>), f32, Cpu, OwnedTape<f32, Cpu>>;

/// How L_IRL is computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IrlSpec<'a> {
    /// Pooled or per instruction.
    pub estimator: IrlEstimator,
    /// Executed (reference) or elementwise semantics.
    pub form: IrlForm,
    /// Instruction of each demonstration (read by the per-instruction estimator).
    pub demo_groups: &'a [usize],
    /// Instruction of each contrast sample.
    pub sample_groups: &'a [usize],
}

/// The masking term of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MaskTerm<'a> {
    /// No masking loss (LC-RL, explicit masks).
    None,
    /// The implicit masking loss.
    Implicit {
        /// Its weight.
        lambda: f32,
        /// Release or paper form.
        form: MaskLossForm,
        /// Perturbations per demonstration.
        repeats: usize,
        /// Paper form: per demonstration, the number of its irrelevant dimensions (the
        /// one-dimension-at-a-time estimate is scaled by it); ignored by the release form.
        irrelevant_dims: &'a [usize],
    },
}

/// Value and gradient of one batch's loss.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchLoss {
    /// L_IRL.
    pub irl: f64,
    /// The masking loss before lambda (0 without one).
    pub mask: f64,
    /// L_IRL + lambda * mask.
    pub total: f64,
    /// d total / d state cost, laid out as the costs (rows x 21).
    pub grad: Vec<f32>,
    /// The (detached) proposal of L_IRL.
    pub proposal: Proposal,
}

fn log_sum_exp(v: impl Iterator<Item = f64> + Clone) -> f64 {
    let m = v.clone().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + v.map(|x| (x - m).exp()).sum::<f64>().ln()
}

fn log_add_exp(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    m + ((a - m).exp() + (b - m).exp()).ln()
}

/// The self-normalised proposal of an importance-sampled batch, q = softmax(-c) over each set
/// (or each instruction group), as log q per member. The reference detaches it: it is a
/// constant of the step, and the loss's gradient is the derivative of the loss with q held at
/// these values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Proposal {
    /// log q of each demonstration.
    pub demos: Vec<f64>,
    /// log q of each contrast sample.
    pub samples: Vec<f64>,
}

/// log softmax(-c).
fn log_softmax_neg(costs: &[f64]) -> Vec<f64> {
    let lse = log_sum_exp(costs.iter().map(|c| -c));
    costs.iter().map(|c| -c - lse).collect()
}

/// log mean exp of `v`.
fn log_mean_exp(v: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = v.clone().count() as f64;
    log_sum_exp(v) - n.ln()
}

/// One side (demos or samples) of the partition estimate with the proposal `log_q` held fixed:
/// its log term and that term's derivative with respect to each member's cost.
fn partition_side(costs: &[f64], form: IrlForm, log_q: &[f64]) -> (f64, Vec<f64>) {
    match form {
        // log( mean_i e^{-c_i} * mean_j 1/q_j ): gradient -softmax(-c)_i.
        IrlForm::Executed => {
            let value =
                log_mean_exp(costs.iter().map(|c| -c)) + log_mean_exp(log_q.iter().map(|l| -l));
            (
                value,
                log_softmax_neg(costs).iter().map(|l| -l.exp()).collect(),
            )
        }
        // log( mean_i e^{-c_i} / q_i ): gradient -softmax(-c - log q)_i, which is -1/n at the
        // point q was computed at (every member the same weight).
        IrlForm::Elementwise => {
            let v: Vec<f64> = costs.iter().zip(log_q).map(|(c, l)| -c - l).collect();
            let lse = log_sum_exp(v.iter().copied());
            let value = lse - (costs.len() as f64).ln();
            (value, v.iter().map(|x| -(x - lse).exp()).collect())
        }
    }
}

/// L = mean(c_D) + log( S-side + D-side ) over one group of demos and samples, with gradients;
/// an empty sample side drops out.
fn irl_group(
    cd: &[f64],
    cs: &[f64],
    form: IrlForm,
    lqd: &[f64],
    lqs: &[f64],
) -> (f64, Vec<f64>, Vec<f64>) {
    let nd = cd.len() as f64;
    let (ad, gd_side) = partition_side(cd, form, lqd);
    let mean_d = cd.iter().sum::<f64>() / nd;
    if cs.is_empty() {
        let gd = gd_side.iter().map(|g| 1.0 / nd + g).collect();
        return (mean_d + ad, gd, Vec::new());
    }
    let (a_s, gs_side) = partition_side(cs, form, lqs);
    let log_z = log_add_exp(a_s, ad);
    let (wd, ws) = ((ad - log_z).exp(), (a_s - log_z).exp());
    let gd = gd_side.iter().map(|g| 1.0 / nd + wd * g).collect();
    let gs = gs_side.iter().map(|g| ws * g).collect();
    (mean_d + log_z, gd, gs)
}

/// The instruction groups of a batch: per group, its demonstration and sample indices (one
/// group holding everything for the pooled estimator).
fn groups(spec: &IrlSpec<'_>, nd: usize, ns: usize) -> Vec<(Vec<usize>, Vec<usize>)> {
    match spec.estimator {
        IrlEstimator::Pooled => vec![((0..nd).collect(), (0..ns).collect())],
        IrlEstimator::PerInstruction => {
            let mut ids = spec.demo_groups.to_vec();
            ids.sort_unstable();
            ids.dedup();
            ids.into_iter()
                .map(|g| {
                    (
                        (0..nd).filter(|i| spec.demo_groups[*i] == g).collect(),
                        (0..ns).filter(|j| spec.sample_groups[*j] == g).collect(),
                    )
                })
                .collect()
        }
    }
}

/// L_IRL of demo costs `cd` and contrast-sample costs `cs`, with its gradients and the proposal
/// it used (`proposal`, or q = softmax(-c) of these costs per group when `None`).
///
/// `IrlForm::Executed` is what the reference trainer executes (its `exp(-c)/q` broadcasts a
/// (B, 1) column against a (B,) vector):
/// `mean(c_D) + log( mean_i e^{-c_S,i} * mean_j 1/q_S,j + mean_i e^{-c_D,i} * mean_j 1/q_D,j )`,
/// q = softmax(-c) per set and detached, so member i's gradient is weighted by e^{-c_i}.
/// `IrlForm::Elementwise` is the reading of its code, `mean(c_D) + log( mean(e^{-c_S}/q_S) +
/// mean(e^{-c_D}/q_D) )` elementwise, every member the same weight. The per-instruction
/// estimator applies the same formula within each instruction's demos and samples (q the
/// softmax within the group) and weights each group by its share of the demos.
pub fn irl_loss(
    cd: &[f64],
    cs: &[f64],
    spec: &IrlSpec<'_>,
    proposal: Option<&Proposal>,
) -> (f64, Vec<f64>, Vec<f64>, Proposal) {
    let (nd, ns) = (cd.len(), cs.len());
    let (mut value, mut gd, mut gs) = (0.0, vec![0.0; nd], vec![0.0; ns]);
    let mut used = Proposal {
        demos: vec![0.0; nd],
        samples: vec![0.0; ns],
    };
    for (members_d, members_s) in groups(spec, nd, ns) {
        let sub_d: Vec<f64> = members_d.iter().map(|i| cd[*i]).collect();
        let sub_s: Vec<f64> = members_s.iter().map(|j| cs[*j]).collect();
        let (lqd, lqs) = match proposal {
            Some(p) => (
                members_d.iter().map(|i| p.demos[*i]).collect(),
                members_s.iter().map(|j| p.samples[*j]).collect(),
            ),
            None => (log_softmax_neg(&sub_d), log_softmax_neg(&sub_s)),
        };
        let weight = members_d.len() as f64 / nd as f64;
        let (v, gdg, gsg) = irl_group(&sub_d, &sub_s, spec.form, &lqd, &lqs);
        value += weight * v;
        for ((i, g), l) in members_d.iter().zip(gdg).zip(&lqd) {
            gd[*i] += weight * g;
            used.demos[*i] = *l;
        }
        for ((j, g), l) in members_s.iter().zip(gsg).zip(&lqs) {
            gs[*j] += weight * g;
            used.samples[*j] = *l;
        }
    }
    (value, gd, gs, used)
}

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The loss of one batch from its per-state costs (`state_costs`, rows x 21, f32): rows
/// `0..demos` are the demonstrations, the next `samples` rows the contrast samples, then (with
/// an implicit masking term) `demos * repeats` perturbed demonstrations, the repeats of each
/// demonstration consecutive.
///
/// Masking loss, release form: mean over demos and repeats of |c(perturbed) - c(demo)| on
/// trajectory costs. Paper form: mean over demos and repeats of sum over waypoints of
/// n_irrelevant * |c(s^(j)) - c(s)| on state costs. The derivative of |x| at 0 is taken as 0.
///
/// `proposal` holds q fixed (finite-difference checks of the detached gradient); `None`
/// computes it from these costs, as training does.
pub fn batch_loss(
    state_costs: &[f32],
    demos: usize,
    samples: usize,
    irl: &IrlSpec<'_>,
    mask: &MaskTerm<'_>,
    proposal: Option<&Proposal>,
) -> BatchLoss {
    let rows = state_costs.len() / WAYPOINTS;
    let traj: Vec<f64> = state_costs
        .chunks_exact(WAYPOINTS)
        .map(|r| r.iter().map(|c| *c as f64).sum())
        .collect();
    let (cd, cs) = (&traj[..demos], &traj[demos..demos + samples]);
    let (irl_value, gd, gs, proposal) = irl_loss(cd, cs, irl, proposal);
    // Gradient per trajectory first, then spread over its waypoints.
    let mut traj_grad = vec![0f64; rows];
    traj_grad[..demos].copy_from_slice(&gd);
    traj_grad[demos..demos + samples].copy_from_slice(&gs);
    let mut state_grad = vec![0f64; rows * WAYPOINTS];
    let (mut mask_value, mut total) = (0.0, irl_value);
    if let MaskTerm::Implicit {
        lambda,
        form,
        repeats,
        irrelevant_dims,
    } = *mask
    {
        let lambda = lambda as f64;
        let first = demos + samples;
        let scale = 1.0 / (demos * repeats) as f64;
        for d in 0..demos {
            for r in 0..repeats {
                let p = first + d * repeats + r;
                match form {
                    MaskLossForm::Release => {
                        let diff = traj[p] - traj[d];
                        mask_value += diff.abs() * scale;
                        let g = lambda * scale * sign(diff);
                        traj_grad[p] += g;
                        traj_grad[d] -= g;
                    }
                    MaskLossForm::Paper => {
                        let w = irrelevant_dims[d] as f64;
                        for t in 0..WAYPOINTS {
                            let diff = state_costs[p * WAYPOINTS + t] as f64
                                - state_costs[d * WAYPOINTS + t] as f64;
                            mask_value += w * diff.abs() * scale;
                            let g = lambda * scale * w * sign(diff);
                            state_grad[p * WAYPOINTS + t] += g;
                            state_grad[d * WAYPOINTS + t] -= g;
                        }
                    }
                }
            }
        }
        total += lambda * mask_value;
    }
    // Rounded to f32 with the rounding error carried to the next entry, so that the f32
    // gradient sums to what the f64 one sums to (0: the loss is invariant to a constant added to
    // every state cost). Plain rounding leaves a residual that every bias gradient, a sum over
    // rows whose terms cancel, picks up whole.
    let mut carry = 0f64;
    let grad = state_grad
        .chunks_exact(WAYPOINTS)
        .zip(&traj_grad)
        .flat_map(|(row, g)| row.iter().map(move |s| s + g))
        .map(|v| {
            let target = v + carry;
            let rounded = target as f32;
            carry = target - rounded as f64;
            rounded
        })
        .collect();
    BatchLoss {
        irl: irl_value,
        mask: mask_value,
        total,
        grad,
        proposal,
    }
}

/// Puts a computed [`BatchLoss`] of `state_costs` on their tape: a scalar holding the loss whose
/// backward step adds `grad_out * loss.grad` into the costs' gradient (accumulating, so other
/// uses of the costs keep their gradient).
pub fn loss_op(state_costs: StateCosts, loss: &BatchLoss, dev: &Cpu) -> Scalar {
    let (costs, mut tape) = state_costs.split_tape();
    let out = dev.tensor(loss.total as f32);
    let costs_ghost = costs.ghost();
    let out_ghost = out.ghost();
    let grad = loss.grad.clone();
    tape.add_backward_op(move |grads| {
        grads.try_alloc_for(&out_ghost)?;
        let go = grads.get(&out_ghost).as_vec()[0];
        let g = grads.get_or_alloc_mut(&costs_ghost)?;
        for (a, b) in g.iter_mut().zip(&grad) {
            *a += go * b;
        }
        Ok(())
    });
    out.put_tape(tape)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pooled(form: IrlForm) -> IrlSpec<'static> {
        IrlSpec {
            estimator: IrlEstimator::Pooled,
            form,
            demo_groups: &[],
            sample_groups: &[],
        }
    }

    /// Central differences of `f` at `x`, component by component.
    fn numeric_grad(f: &dyn Fn(&[f64]) -> f64, x: &[f64]) -> Vec<f64> {
        (0..x.len())
            .map(|i| {
                let h = 1e-6;
                let (mut a, mut b) = (x.to_vec(), x.to_vec());
                a[i] += h;
                b[i] -= h;
                (f(&a) - f(&b)) / (2.0 * h)
            })
            .collect()
    }

    #[test]
    fn executed_irl_is_the_broadcast_formula_with_the_detached_gradient() {
        let cd = [1.0, 2.0];
        let cs = [0.5, 3.0, 1.5];
        let (v, gd, gs, q) = irl_loss(&cd, &cs, &pooled(IrlForm::Executed), None);
        // The (B, B) broadcast written out: mean_ij e^{-c_i} / q_j.
        let side = |c: &[f64]| {
            let z: f64 = c.iter().map(|x| (-x).exp()).sum();
            let q: Vec<f64> = c.iter().map(|x| (-x).exp() / z).collect();
            let n = c.len() as f64;
            let mut s = 0.0;
            for i in c {
                for qj in &q {
                    s += (-i).exp() / qj;
                }
            }
            s / (n * n)
        };
        let expect = 1.5 + (side(&cs) + side(&cd)).ln();
        assert!((v - expect).abs() < 1e-12, "{v} vs {expect}");
        // The gradient is the derivative with q held at the point's values (detached), and each
        // member is weighted by e^{-c_i}.
        let spec = pooled(IrlForm::Executed);
        let f = |x: &[f64]| irl_loss(&x[..2], &x[2..], &spec, Some(&q)).0;
        let num = numeric_grad(&f, &[cd[0], cd[1], cs[0], cs[1], cs[2]]);
        for (a, b) in gd.iter().chain(&gs).zip(&num) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
        assert!((gs[0] / gs[2] - (1.0f64).exp()).abs() < 1e-9);
    }

    #[test]
    fn elementwise_irl_weights_every_member_the_same() {
        let cd = [1.0, 2.0];
        let cs = [0.5, 3.0, 1.5];
        let (v, gd, gs, q) = irl_loss(&cd, &cs, &pooled(IrlForm::Elementwise), None);
        let zd: f64 = cd.iter().map(|c| (-c).exp()).sum();
        let zs: f64 = cs.iter().map(|c| (-c).exp()).sum();
        assert!((v - (1.5 + (zs + zd).ln())).abs() < 1e-12);
        for g in &gd {
            assert!((g - (0.5 - zd / (2.0 * (zs + zd)))).abs() < 1e-12);
        }
        for g in &gs {
            assert!((g + zs / (3.0 * (zs + zd))).abs() < 1e-12);
        }
        let spec = pooled(IrlForm::Elementwise);
        let f = |x: &[f64]| irl_loss(&x[..2], &x[2..], &spec, Some(&q)).0;
        let num = numeric_grad(&f, &[cd[0], cd[1], cs[0], cs[1], cs[2]]);
        for (a, b) in gd.iter().chain(&gs).zip(&num) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
    }

    #[test]
    fn per_instruction_reduces_to_pooled_for_one_group_and_sums_groups() {
        let cd = [1.0, 2.0];
        let cs = [0.5, 3.0, 1.5];
        for form in [IrlForm::Executed, IrlForm::Elementwise] {
            let one = IrlSpec {
                estimator: IrlEstimator::PerInstruction,
                form,
                demo_groups: &[4, 4],
                sample_groups: &[4, 4, 4],
            };
            let (a, ga, _, _) = irl_loss(&cd, &cs, &one, None);
            let (b, gb, _, _) = irl_loss(&cd, &cs, &pooled(form), None);
            assert!((a - b).abs() < 1e-12 && (ga[0] - gb[0]).abs() < 1e-12);
            let two = IrlSpec {
                demo_groups: &[0, 1],
                sample_groups: &[0, 1, 1],
                ..one
            };
            let (v, _, _, _) = irl_loss(&cd, &cs, &two, None);
            let (g0, _, _, _) = irl_loss(&[1.0], &[0.5], &pooled(form), None);
            let (g1, _, _, _) = irl_loss(&[2.0], &[3.0, 1.5], &pooled(form), None);
            assert!((v - 0.5 * (g0 + g1)).abs() < 1e-12, "{v}");
        }
    }

    #[test]
    fn batch_loss_gradient_matches_finite_differences() {
        // 2 demos, 3 samples, 2 repeats: 9 rows of 21 state costs. Perturbed rows (5..9) sit at
        // least 0.05 per state away from their demonstration, so that no |x| kink lies within
        // the difference step.
        let rows = 9;
        let costs: Vec<f32> = (0..rows * WAYPOINTS)
            .map(|k| {
                let row = k / WAYPOINTS;
                let shift = if row >= 5 {
                    0.05 * (row - 4) as f32
                } else {
                    0.0
                };
                ((k * 37 % 101) as f32 / 101.0 - 0.5) * 0.3 + shift
            })
            .collect();
        for estimator in [IrlEstimator::Pooled, IrlEstimator::PerInstruction] {
            for form in [IrlForm::Executed, IrlForm::Elementwise] {
                for mask_form in [MaskLossForm::Release, MaskLossForm::Paper] {
                    let spec = IrlSpec {
                        estimator,
                        form,
                        demo_groups: &[0, 1],
                        sample_groups: &[1, 0, 1],
                    };
                    let mask = MaskTerm::Implicit {
                        lambda: 3.0,
                        form: mask_form,
                        repeats: 2,
                        irrelevant_dims: &[5, 2],
                    };
                    let loss = batch_loss(&costs, 2, 3, &spec, &mask, None);
                    let q = loss.proposal.clone();
                    let f = |x: &[f64]| {
                        let c: Vec<f32> = x.iter().map(|v| *v as f32).collect();
                        batch_loss(&c, 2, 3, &spec, &mask, Some(&q)).total
                    };
                    for k in [0, 20, 21, 44, 70, 110, 130, 188] {
                        let h = 1e-3;
                        let mut a: Vec<f64> = costs.iter().map(|v| *v as f64).collect();
                        let mut b = a.clone();
                        a[k] += h;
                        b[k] -= h;
                        let num = (f(&a) - f(&b)) / (2.0 * h);
                        let got = loss.grad[k] as f64;
                        assert!(
                            (got - num).abs() < 1e-4 * (1.0 + num.abs()),
                            "{estimator:?} {form:?} {mask_form:?} [{k}]: {got} vs {num}"
                        );
                    }
                    // The gradient sums to zero (shift invariance), in f32 too.
                    let sum: f64 = loss.grad.iter().map(|g| *g as f64).sum();
                    assert!(sum.abs() < 1e-7, "{sum}");
                }
            }
        }
    }

    #[test]
    fn loss_op_accumulates_into_an_existing_gradient() {
        let dev = Cpu::default();
        let x = dev.tensor_from_vec(vec![0.1f32; 2 * WAYPOINTS], (2, Const::<WAYPOINTS>));
        let taped = x.clone().traced(Gradients::leaky());
        let loss = BatchLoss {
            irl: 0.0,
            mask: 0.0,
            total: 1.0,
            grad: vec![2.0; 2 * WAYPOINTS],
            proposal: Proposal::default(),
        };
        // A second use of the same tensor: its gradient (1 per element) must survive.
        let other = taped.with_empty_tape().sum::<(), Axes2<0, 1>>();
        let total = loss_op(taped, &loss, &dev) + other;
        let g = total.backward();
        assert!(g.get(&x).as_vec().iter().all(|v| (*v - 3.0).abs() < 1e-6));
    }
}
