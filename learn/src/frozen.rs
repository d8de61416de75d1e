//! A forward-only copy of the reward model for evaluation: the parameters read out of the dfdx
//! network once, then the FiLM + MLP evaluated with blocked matrix products (matrixmultiply) on
//! row chunks in parallel (rayon). Training stays in dfdx; this only speeds up evaluation, and a
//! test checks it against the dfdx forward pass.

use crate::encoder::EMBED_DIM;
use crate::model::RewardModel;
use mirl_sim::state::{StateLayout, WAYPOINTS};
use rayon::prelude::*;

const D: usize = StateLayout::DIM;
const H1: usize = 128;
const H2: usize = 256;
const H3: usize = 128;
/// State rows per parallel chunk.
const CHUNK: usize = 1024;

/// The reward model's parameters, row-major (out x in), ready for evaluation.
#[derive(Clone, Debug)]
pub struct FrozenModel {
    cond_w: Vec<f32>,
    cond_b: Vec<f32>,
    gamma_w: Vec<f32>,
    gamma_b: Vec<f32>,
    beta_w: Vec<f32>,
    beta_b: Vec<f32>,
    w1: Vec<f32>,
    b1: Vec<f32>,
    w2: Vec<f32>,
    b2: Vec<f32>,
    w3: Vec<f32>,
    b3: Vec<f32>,
    w4: Vec<f32>,
    b4: f32,
}

fn matvec(w: &[f32], b: &[f32], x: &[f32]) -> Vec<f32> {
    b.iter()
        .enumerate()
        .map(|(o, bias)| {
            bias + w[o * x.len()..(o + 1) * x.len()]
                .iter()
                .zip(x)
                .map(|(a, v)| a * v)
                .sum::<f32>()
        })
        .collect()
}

/// tanh by a rational minimax approximation (the degree-13/6 form Eigen uses for f32), branch
/// free so that it vectorises; absolute error below 1e-6 (checked by a test).
#[inline(always)]
#[allow(clippy::excessive_precision)]
pub fn fast_tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = x2 * -2.760_768_5e-16 + 2.000_187_9e-13;
    let p = p * x2 + -8.604_671_5e-11;
    let p = p * x2 + 5.122_297e-8;
    let p = p * x2 + 1.485_722_4e-5;
    let p = p * x2 + 6.372_619_3e-4;
    let p = p * x2 + 4.893_524_6e-3;
    let q = x2 * 1.198_258_4e-6 + 1.185_347_1e-4;
    let q = q * x2 + 2.268_434_6e-3;
    let q = q * x2 + 4.893_525_2e-3;
    x * p / q
}

/// out (rows x n) = act(x (rows x k) * w^T + b), with w (n x k) row-major.
fn layer(
    x: &[f32],
    rows: usize,
    k: usize,
    w: &[f32],
    b: &[f32],
    n: usize,
    act: impl Fn(f32) -> f32,
) -> Vec<f32> {
    let mut out = vec![0f32; rows * n];
    for r in 0..rows {
        out[r * n..(r + 1) * n].copy_from_slice(b);
    }
    // SAFETY: the slices hold rows*k, n*k and rows*n elements, matching the strides given.
    unsafe {
        matrixmultiply::sgemm(
            rows,
            k,
            n,
            1.0,
            x.as_ptr(),
            k as isize,
            1,
            w.as_ptr(),
            1,
            k as isize,
            1.0,
            out.as_mut_ptr(),
            n as isize,
            1,
        );
    }
    out.iter_mut().for_each(|v| *v = act(*v));
    out
}

impl FrozenModel {
    /// Reads the parameters of `model`.
    pub fn new(model: &RewardModel) -> Self {
        let n = &model.net;
        FrozenModel {
            cond_w: n.0.weight.as_vec(),
            cond_b: n.0.bias.as_vec(),
            gamma_w: n.1.weight.as_vec(),
            gamma_b: n.1.bias.as_vec(),
            beta_w: n.2.weight.as_vec(),
            beta_b: n.2.bias.as_vec(),
            w1: n.3.0.0.weight.as_vec(),
            b1: n.3.0.0.bias.as_vec(),
            w2: n.3.1.0.weight.as_vec(),
            b2: n.3.1.0.bias.as_vec(),
            w3: n.3.2.0.weight.as_vec(),
            b3: n.3.2.0.bias.as_vec(),
            w4: n.3.3.weight.as_vec(),
            b4: n.3.3.bias.as_vec()[0],
        }
    }

    /// Trajectory costs of `states` (n x 21 x 19) under one instruction embedding.
    pub fn trajectory_costs(&self, states: &[f32], embedding: &[f32]) -> Vec<f32> {
        assert_eq!(embedding.len(), EMBED_DIM, "embedding width");
        let cond = matvec(&self.cond_w, &self.cond_b, embedding);
        let gamma = matvec(&self.gamma_w, &self.gamma_b, &cond);
        let beta = matvec(&self.beta_w, &self.beta_b, &cond);
        let per_state: Vec<f32> = states
            .par_chunks(CHUNK * D)
            .flat_map_iter(|chunk| {
                let rows = chunk.len() / D;
                let x: Vec<f32> = chunk
                    .iter()
                    .enumerate()
                    .map(|(k, s)| gamma[k % D] * s + beta[k % D])
                    .collect();
                let h1 = layer(&x, rows, D, &self.w1, &self.b1, H1, |v| v.max(0.0));
                let h2 = layer(&h1, rows, H1, &self.w2, &self.b2, H2, fast_tanh);
                let h3 = layer(&h2, rows, H2, &self.w3, &self.b3, H3, fast_tanh);
                h3.chunks_exact(H3)
                    .map(|h| self.b4 + h.iter().zip(&self.w4).map(|(a, w)| a * w).sum::<f32>())
                    .collect::<Vec<f32>>()
            })
            .collect();
        per_state
            .chunks_exact(WAYPOINTS)
            .map(|c| c.iter().sum())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_is_accurate() {
        let mut worst = 0f32;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((fast_tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 1e-6, "{worst}");
        assert_eq!(fast_tanh(100.0), fast_tanh(7.905_311));
        assert!((fast_tanh(100.0) - 1.0).abs() < 1e-6);
    }
}
