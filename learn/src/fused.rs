//! The cost MLP (19 -> 128 ReLU -> 256 Tanh -> 128 Tanh -> 1) as one fused dfdx operation: the
//! forward pass runs on blocked matrix products (matrixmultiply) over row chunks in parallel
//! (rayon), keeps its activations, and records a single backward step on the tape that writes
//! the gradients of the input rows and of all eight parameter tensors. The rest of the model
//! (condition, FiLM, losses, Adam) stays ordinary dfdx; a test checks this operation's
//! gradients against the plain dfdx layers.

use crate::network::{Network, StateDim};
use dfdx::prelude::*;
use rayon::prelude::*;

const D: usize = 19;
const H1: usize = 128;
const H2: usize = 256;
const H3: usize = 128;
/// Rows per parallel chunk.
const CHUNK: usize = 2048;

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

/// c (m x n) = beta * c + a (m x k) * b (k x n), with explicit row and column strides.
#[allow(clippy::too_many_arguments)]
fn mm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    rsa: usize,
    csa: usize,
    b: &[f32],
    rsb: usize,
    csb: usize,
    c: &mut [f32],
    beta: f32,
) {
    debug_assert!(c.len() >= m * n);
    // SAFETY: callers pass slices that cover every element addressed by these strides.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// The MLP's parameters, row-major (out x in).
#[derive(Clone, Debug)]
pub(crate) struct Weights {
    w1: Vec<f32>,
    b1: Vec<f32>,
    w2: Vec<f32>,
    b2: Vec<f32>,
    w3: Vec<f32>,
    b3: Vec<f32>,
    w4: Vec<f32>,
    b4: f32,
}

/// Activations of one chunk.
struct Chunk {
    rows: usize,
    x: Vec<f32>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    h3: Vec<f32>,
    y: Vec<f32>,
}

fn dense(
    x: &[f32],
    rows: usize,
    k: usize,
    w: &[f32],
    b: &[f32],
    n: usize,
    act: impl Fn(f32) -> f32,
) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * n);
    for _ in 0..rows {
        out.extend_from_slice(b);
    }
    mm(rows, k, n, x, k, 1, w, 1, k, &mut out, 1.0);
    out.iter_mut().for_each(|v| *v = act(*v));
    out
}

impl Weights {
    /// Copies the MLP parameters out of `net`.
    pub(crate) fn from_network(net: &Network) -> Self {
        let m = &net.3;
        Weights {
            w1: m.0.0.weight.as_vec(),
            b1: m.0.0.bias.as_vec(),
            w2: m.1.0.weight.as_vec(),
            b2: m.1.0.bias.as_vec(),
            w3: m.2.0.weight.as_vec(),
            b3: m.2.0.bias.as_vec(),
            w4: m.3.weight.as_vec(),
            b4: m.3.bias.as_vec()[0],
        }
    }

    /// Per-row costs of `x` (rows x 19), row chunks in parallel, no activations kept.
    pub(crate) fn costs(&self, x: &[f32]) -> Vec<f32> {
        x.par_chunks(CHUNK * D)
            .flat_map_iter(|xc| forward(self, xc).y)
            .collect()
    }
}

fn forward(w: &Weights, x: &[f32]) -> Chunk {
    let rows = x.len() / D;
    let h1 = dense(x, rows, D, &w.w1, &w.b1, H1, |v| v.max(0.0));
    let h2 = dense(&h1, rows, H1, &w.w2, &w.b2, H2, fast_tanh);
    let h3 = dense(&h2, rows, H2, &w.w3, &w.b3, H3, fast_tanh);
    let y = h3
        .chunks_exact(H3)
        .map(|h| w.b4 + h.iter().zip(&w.w4).map(|(a, b)| a * b).sum::<f32>())
        .collect();
    Chunk {
        rows,
        x: x.to_vec(),
        h1,
        h2,
        h3,
        y,
    }
}

/// Gradients of one chunk: input rows, then w1, b1, w2, b2, w3, b3, w4, b4.
struct ChunkGrads {
    gx: Vec<f32>,
    params: [Vec<f32>; 8],
}

/// Column sums of a row-major (rows x n) matrix, accumulated in f64: a bias gradient sums
/// per-row terms that largely cancel (L_IRL's weights sum to zero), so f32 partial sums would
/// lose most of its digits.
fn column_sums(g: &[f32], n: usize) -> Vec<f32> {
    let mut s = vec![0f64; n];
    for row in g.chunks_exact(n) {
        for (a, v) in s.iter_mut().zip(row) {
            *a += *v as f64;
        }
    }
    s.into_iter().map(|v| v as f32).collect()
}

fn backward(w: &Weights, c: &Chunk, gy: &[f32]) -> ChunkGrads {
    let r = c.rows;
    let mut gw4 = vec![0f32; H3];
    for (g, h) in gy.iter().zip(c.h3.chunks_exact(H3)) {
        for (a, v) in gw4.iter_mut().zip(h) {
            *a += g * v;
        }
    }
    let gb4 = vec![gy.iter().map(|v| *v as f64).sum::<f64>() as f32];
    // Layer 3: z3 -> h3 = tanh(z3).
    let mut gz3 = Vec::with_capacity(r * H3);
    for (g, h) in gy.iter().zip(c.h3.chunks_exact(H3)) {
        gz3.extend(h.iter().zip(&w.w4).map(|(hv, wv)| g * wv * (1.0 - hv * hv)));
    }
    let mut gw3 = vec![0f32; H3 * H2];
    mm(H3, r, H2, &gz3, 1, H3, &c.h2, H2, 1, &mut gw3, 0.0);
    let gb3 = column_sums(&gz3, H3);
    let mut gz2 = vec![0f32; r * H2];
    mm(r, H3, H2, &gz3, H3, 1, &w.w3, H2, 1, &mut gz2, 0.0);
    gz2.iter_mut()
        .zip(&c.h2)
        .for_each(|(g, h)| *g *= 1.0 - h * h);
    // Layer 2.
    let mut gw2 = vec![0f32; H2 * H1];
    mm(H2, r, H1, &gz2, 1, H2, &c.h1, H1, 1, &mut gw2, 0.0);
    let gb2 = column_sums(&gz2, H2);
    let mut gz1 = vec![0f32; r * H1];
    mm(r, H2, H1, &gz2, H2, 1, &w.w2, H1, 1, &mut gz1, 0.0);
    gz1.iter_mut().zip(&c.h1).for_each(|(g, h)| {
        if *h <= 0.0 {
            *g = 0.0
        }
    });
    // Layer 1.
    let mut gw1 = vec![0f32; H1 * D];
    mm(H1, r, D, &gz1, 1, H1, &c.x, D, 1, &mut gw1, 0.0);
    let gb1 = column_sums(&gz1, H1);
    let mut gx = vec![0f32; r * D];
    mm(r, H1, D, &gz1, H1, 1, &w.w1, D, 1, &mut gx, 0.0);
    ChunkGrads {
        gx,
        params: [gw1, gb1, gw2, gb2, gw3, gb3, gw4, gb4],
    }
}

fn add_into(dst: &mut [f32], src: &[f32]) {
    for (a, b) in dst.iter_mut().zip(src) {
        *a += b;
    }
}

/// Per-row costs (n, 1) of `rows` (n, 19) through the network's MLP, as one tape operation.
pub fn mlp_costs<T: Tape<f32, Cpu>>(
    net: &Network,
    dev: &Cpu,
    rows: Tensor<(usize, StateDim), f32, Cpu, T>,
) -> Tensor<(usize, Const<1>), f32, Cpu, T> {
    let m = &net.3;
    let weights = Weights::from_network(net);
    let (rows, mut tape) = rows.split_tape();
    let n = rows.shape().0;
    let x = rows.as_vec();
    let chunks: Vec<Chunk> = x
        .par_chunks(CHUNK * D)
        .map(|xc| forward(&weights, xc))
        .collect();
    let y: Vec<f32> = chunks.iter().flat_map(|c| c.y.iter().copied()).collect();
    let out = dev.tensor_from_vec(y, (n, Const::<1>));
    let rows_ghost = rows.ghost();
    let out_ghost = out.ghost();
    let param_ghosts = (
        m.0.0.weight.ghost(),
        m.0.0.bias.ghost(),
        m.1.0.weight.ghost(),
        m.1.0.bias.ghost(),
        m.2.0.weight.ghost(),
        m.2.0.bias.ghost(),
        m.3.weight.ghost(),
        m.3.bias.ghost(),
    );
    tape.add_backward_op(move |grads| {
        grads.try_alloc_for(&out_ghost)?;
        let gy = grads.get(&out_ghost).as_vec();
        let mut offsets = Vec::with_capacity(chunks.len());
        let mut start = 0;
        for c in &chunks {
            offsets.push(start);
            start += c.rows;
        }
        let parts: Vec<ChunkGrads> = chunks
            .par_iter()
            .zip(offsets.par_iter())
            .map(|(c, o)| backward(&weights, c, &gy[*o..*o + c.rows]))
            .collect();
        let gx: Vec<f32> = parts.iter().flat_map(|p| p.gx.iter().copied()).collect();
        add_into(grads.get_or_alloc_mut(&rows_ghost)?, &gx);
        let sum = |k: usize| {
            let mut total = parts[0].params[k].clone();
            for p in &parts[1..] {
                add_into(&mut total, &p.params[k]);
            }
            total
        };
        let (g0, g1, g2, g3, g4, g5, g6, g7) = &param_ghosts;
        add_into(grads.get_or_alloc_mut(g0)?, &sum(0));
        add_into(grads.get_or_alloc_mut(g1)?, &sum(1));
        add_into(grads.get_or_alloc_mut(g2)?, &sum(2));
        add_into(grads.get_or_alloc_mut(g3)?, &sum(3));
        add_into(grads.get_or_alloc_mut(g4)?, &sum(4));
        add_into(grads.get_or_alloc_mut(g5)?, &sum(5));
        add_into(grads.get_or_alloc_mut(g6)?, &sum(6));
        add_into(grads.get_or_alloc_mut(g7)?, &sum(7));
        Ok(())
    });
    out.put_tape(tape)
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
        assert!((fast_tanh(100.0) - 1.0).abs() < 1e-6);
    }
}
