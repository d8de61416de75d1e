//! Loss terms on dfdx tensors: L_IRL (MaxEnt IRL with self-normalised importance sampling,
//! pooled as released or per instruction) and the implicit masking loss in its two forms.

use dfdx::prelude::*;

/// A taped 1-d tensor of trajectory costs.
pub type Costs = Tensor<(usize,), f32, Cpu, OwnedTape<f32, Cpu>>;
/// A taped scalar loss.
pub type Scalar = Tensor<(), f32, Cpu, OwnedTape<f32, Cpu>>;

/// log of the self-normalised proposal q = softmax(-c) over `costs` (a constant, no gradient).
fn log_q(costs: &[f32]) -> Vec<f32> {
    let m = costs.iter().map(|c| -c).fold(f32::NEG_INFINITY, f32::max);
    let lse = m + costs.iter().map(|c| (-c - m).exp()).sum::<f32>().ln();
    costs.iter().map(|c| -c - lse).collect()
}

/// log( sum_i exp(-c_i - offset_i) ) with constant offsets; entries with an infinite offset drop out.
fn log_sum_exp_shifted(costs: Costs, offsets: Vec<f32>, dev: &Cpu) -> Scalar {
    let n = offsets.len();
    let offsets = dev.tensor_from_vec(offsets, (n,));
    (costs.negate() - offsets).logsumexp::<(), Axis<0>>()
}

/// log(exp(a) + exp(b)) of two scalars, stabilised by their (constant) maximum.
fn log_add_exp(a: Scalar, b: Scalar) -> Scalar {
    let m = a.array().max(b.array());
    ((a - m).exp() + (b - m).exp()).ln() + m
}

/// The release's pooled estimator:
/// L = mean(c_D) + log( mean(exp(-c_S)/q_S) + mean(exp(-c_D)/q_D) ), q = softmax(-c) per batch.
pub fn irl_pooled(c_demo: Costs, c_sample: Costs, dev: &Cpu) -> Scalar {
    let (nd, ns) = (c_demo.shape().0, c_sample.shape().0);
    let qd = log_q(&c_demo.as_vec());
    let qs = log_q(&c_sample.as_vec());
    let off_d: Vec<f32> = qd.iter().map(|l| l + (nd as f32).ln()).collect();
    let off_s: Vec<f32> = qs.iter().map(|l| l + (ns as f32).ln()).collect();
    let mean_d = c_demo.with_empty_tape().mean::<(), Axis<0>>();
    let ld = log_sum_exp_shifted(c_demo, off_d, dev);
    let ls = log_sum_exp_shifted(c_sample, off_s, dev);
    mean_d + log_add_exp(ls, ld)
}

/// The per-instruction alternative: the same estimator within each instruction group (demos and
/// samples carrying that instruction), weighted by the group's share of the demos.
/// `demo_group[i]` and `sample_group[j]` name the instruction of each entry.
pub fn irl_per_instruction(
    c_demo: Costs,
    c_sample: Costs,
    demo_group: &[usize],
    sample_group: &[usize],
    dev: &Cpu,
) -> Scalar {
    let nd = demo_group.len();
    let cd = c_demo.as_vec();
    let cs = c_sample.as_vec();
    let mut groups: Vec<usize> = demo_group.to_vec();
    groups.sort_unstable();
    groups.dedup();
    let mut total: Option<Scalar> = None;
    for g in groups {
        let members_d: Vec<usize> = (0..nd).filter(|i| demo_group[*i] == g).collect();
        let members_s: Vec<usize> = (0..sample_group.len())
            .filter(|j| sample_group[*j] == g)
            .collect();
        let weight = members_d.len() as f32 / nd as f32;
        let offsets = |costs: &[f32], members: &[usize]| -> Vec<f32> {
            let sub: Vec<f32> = members.iter().map(|i| costs[*i]).collect();
            let lq = log_q(&sub);
            let mut off = vec![f32::INFINITY; costs.len()];
            for (k, i) in members.iter().enumerate() {
                off[*i] = lq[k] + (members.len() as f32).ln();
            }
            off
        };
        let mut indicator = vec![0f32; nd];
        for i in &members_d {
            indicator[*i] = 1.0 / members_d.len() as f32;
        }
        let mean_d =
            (c_demo.with_empty_tape() * dev.tensor_from_vec(indicator, (nd,))).sum::<(), Axis<0>>();
        let ld = log_sum_exp_shifted(c_demo.with_empty_tape(), offsets(&cd, &members_d), dev);
        let logz = if members_s.is_empty() {
            ld
        } else {
            let ls = log_sum_exp_shifted(c_sample.with_empty_tape(), offsets(&cs, &members_s), dev);
            log_add_exp(ls, ld)
        };
        let term = (mean_d + logz) * weight;
        total = Some(match total {
            Some(t) => t + term,
            None => term,
        });
    }
    // Carry the original tapes (the network's forward pass) into the result.
    let anchor = (c_demo.sum::<(), Axis<0>>() + c_sample.sum::<(), Axis<0>>()) * 0.0;
    match total {
        Some(t) => t + anchor,
        None => anchor,
    }
}

/// The release's masking loss: mean |c(perturbed) - c(demo)| over demos x repeats, where
/// `perturbed` holds `repeats` consecutive perturbations of each demo.
pub fn mask_loss_release(c_demo: Costs, c_perturbed: Costs, repeats: usize) -> Scalar {
    let nd = c_demo.shape().0;
    let p = c_perturbed.reshape_like(&(nd, repeats));
    let d = c_demo.broadcast_like::<_, Axis<1>>(&(nd, repeats));
    (p - d).abs().mean::<(), Axes2<0, 1>>()
}

/// The paper's masking loss from per-state costs: sum over states of
/// weight * |c(s^(j)) - c(s)|, averaged over demos and repeats. `weights` is (nd, repeats, 21):
/// the number of irrelevant dimensions of the demo's mask (0 when none).
pub fn mask_loss_paper(
    demo_states: Tensor<(usize, Const<21>), f32, Cpu, OwnedTape<f32, Cpu>>,
    perturbed_states: Tensor<(usize, Const<21>), f32, Cpu, OwnedTape<f32, Cpu>>,
    repeats: usize,
    weights: Vec<f32>,
    dev: &Cpu,
) -> Scalar {
    let nd = demo_states.shape().0;
    let shape = (nd, repeats, Const::<21>);
    let p = perturbed_states.reshape_like(&shape);
    let d = demo_states.broadcast_like::<_, Axis<1>>(&shape);
    let w = dev.tensor_from_vec(weights, shape);
    ((p - d).abs() * w)
        .sum::<(usize, usize), Axis<2>>()
        .mean::<(), Axes2<0, 1>>()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn taped(dev: &Cpu, v: Vec<f32>) -> (Costs, Tensor<(usize,), f32, Cpu>) {
        let n = v.len();
        let t = dev.tensor_from_vec(v, (n,));
        (t.clone().traced(Gradients::leaky()), t)
    }

    #[test]
    fn pooled_irl_matches_hand_computation_and_gradient() {
        let dev = Cpu::default();
        let cd = vec![1.0f32, 2.0];
        let cs = vec![0.5f32, 3.0, 1.5];
        let (d, dt) = taped(&dev, cd.clone());
        let (s, st) = taped(&dev, cs.clone());
        let loss = irl_pooled(d, s, &dev);
        // Value: each exp(-c)/q equals the batch's sum of exp(-c).
        let zd: f32 = cd.iter().map(|c| (-c).exp()).sum();
        let zs: f32 = cs.iter().map(|c| (-c).exp()).sum();
        let expect = 1.5 + (zs + zd).ln();
        assert!(
            (loss.array() - expect).abs() < 1e-5,
            "{} vs {expect}",
            loss.array()
        );
        let g = loss.backward();
        // d/dc_D,i = 1/nd - Z_D / (nd (Z_S + Z_D)); d/dc_S,j = - Z_S / (ns (Z_S + Z_D)).
        let gd = g.get(&dt).as_vec();
        let gs = g.get(&st).as_vec();
        for v in &gd {
            assert!((v - (0.5 - zd / (2.0 * (zs + zd)))).abs() < 1e-5);
        }
        for v in &gs {
            assert!((v - (-zs / (3.0 * (zs + zd)))).abs() < 1e-5);
        }
    }

    #[test]
    fn per_instruction_irl_reduces_to_pooled_for_one_group() {
        let dev = Cpu::default();
        let (d, _) = taped(&dev, vec![1.0, 2.0]);
        let (s, _) = taped(&dev, vec![0.5, 3.0, 1.5]);
        let pooled = irl_pooled(d, s, &dev).array();
        let (d, _) = taped(&dev, vec![1.0, 2.0]);
        let (s, _) = taped(&dev, vec![0.5, 3.0, 1.5]);
        let per = irl_per_instruction(d, s, &[4, 4], &[4, 4, 4], &dev).array();
        assert!((pooled - per).abs() < 1e-5);
        // Two groups: the weighted sum of the two groups' own estimates.
        let (d, _) = taped(&dev, vec![1.0, 2.0]);
        let (s, _) = taped(&dev, vec![0.5, 3.0, 1.5]);
        let two = irl_per_instruction(d, s, &[0, 1], &[0, 1, 1], &dev).array();
        let g0 = 1.0 + ((-0.5f32).exp() + (-1.0f32).exp()).ln();
        let g1 = 2.0 + ((-3.0f32).exp() + (-1.5f32).exp() + (-2.0f32).exp()).ln();
        assert!((two - 0.5 * (g0 + g1)).abs() < 1e-5, "{two}");
    }

    #[test]
    fn mask_losses_on_tiny_cases() {
        let dev = Cpu::default();
        let (d, _) = taped(&dev, vec![1.0, -2.0]);
        let (p, _) = taped(&dev, vec![1.5, 0.0, -2.0, -1.0]);
        // |1.5-1|, |0-1|, |-2+2|, |-1+2| -> mean 0.625
        assert!((mask_loss_release(d, p, 2).array() - 0.625).abs() < 1e-6);
        let ds = dev
            .tensor_from_vec(vec![1.0f32; 21], (1, Const::<21>))
            .traced(Gradients::leaky());
        let ps = dev
            .tensor_from_vec(vec![2.0f32; 21], (1, Const::<21>))
            .traced(Gradients::leaky());
        let l = mask_loss_paper(ds, ps, 1, vec![3.0; 21], &dev).array();
        assert!((l - 63.0).abs() < 1e-4, "{l}");
    }
}
