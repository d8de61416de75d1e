//! Statistics over per-seed values, for the regression gate, the claims table and the summaries:
//! Student's t distribution (CDF and quantiles), means, standard deviations and standard errors,
//! t intervals of a mean and Fieller's interval of a ratio of paired means. Each interval's
//! coverage at 3 and 5 seeds is simulated in this module's tests.

/// The two-sided coverage of every interval the analysis reports (t, Fieller, Welch, Wilson,
/// the data-factor and change intervals), and so the level of every verdict drawn from one.
pub const COVERAGE: f64 = 0.90;

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, 9 terms; relative error below 1e-13).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 - x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// ln of the normalising constant of Student's t density with `df` degrees of freedom.
fn t_ln_norm(df: f64) -> f64 {
    ln_gamma((df + 1.0) / 2.0) - ln_gamma(df / 2.0) - 0.5 * (df * std::f64::consts::PI).ln()
}

/// P(T <= x) for Student's t with `df` degrees of freedom (composite Simpson's rule on the
/// density from 0 to |x|; absolute error below 1e-9 for df >= 1 and |x| <= 50).
pub fn t_cdf(x: f64, df: f64) -> f64 {
    let a = x.abs().min(1e3);
    let ln_norm = t_ln_norm(df);
    let density = |x: f64| (ln_norm - (df + 1.0) / 2.0 * (1.0 + x * x / df).ln()).exp();
    let n = 4000;
    let h = a / n as f64;
    let mut s = density(0.0) + density(a);
    for i in 1..n {
        let w = if i % 2 == 1 { 4.0 } else { 2.0 };
        s += w * density(i as f64 * h);
    }
    let half = (s * h / 3.0).min(0.5);
    if x >= 0.0 { 0.5 + half } else { 0.5 - half }
}

/// The `p` quantile of Student's t with `df` degrees of freedom, for 0.5 <= p < 1 (bisection on
/// [`t_cdf`] to 1e-10; each (p, df) computed once per thread).
pub fn t_quantile(p: f64, df: f64) -> f64 {
    thread_local! {
        static KNOWN: std::cell::RefCell<std::collections::HashMap<(u64, u64), f64>> =
            Default::default();
    }
    let key = (p.to_bits(), df.to_bits());
    if let Some(q) = KNOWN.with(|k| k.borrow().get(&key).copied()) {
        return q;
    }
    let q = t_quantile_uncached(p, df);
    KNOWN.with(|k| k.borrow_mut().insert(key, q));
    q
}

fn t_quantile_uncached(p: f64, df: f64) -> f64 {
    assert!(
        (0.5..1.0).contains(&p) && df >= 1.0,
        "t quantile of p {p}, df {df}"
    );
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while t_cdf(hi, df) < p {
        hi *= 2.0;
    }
    while hi - lo > 1e-10 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Mean of `v` (NaN when empty).
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Sample standard deviation of `v` (n - 1 in the denominator; 0 for fewer than two values).
pub fn std_dev(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Standard error of the mean of `v`.
pub fn std_err(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    std_dev(v) / (v.len() as f64).sqrt()
}

/// Standard error of mean(b) - mean(a) with the pooled variance of the two samples (the
/// equal-variance two-sample t test), and its degrees of freedom.
pub fn pooled_diff_se(a: &[f64], b: &[f64]) -> (f64, f64) {
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let df = na + nb - 2.0;
    if df < 1.0 {
        return (0.0, df.max(0.0));
    }
    let ss = |v: &[f64]| {
        let m = mean(v);
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>()
    };
    let pooled = (ss(a) + ss(b)) / df;
    ((pooled * (1.0 / na + 1.0 / nb)).sqrt(), df)
}

/// The two-sided `coverage` t interval of the mean of `v`: (mean, (lo, hi)); `None` for fewer
/// than two values. Exact on normal data at any n.
pub fn t_interval(v: &[f64], coverage: f64) -> Option<(f64, (f64, f64))> {
    if v.len() < 2 {
        return None;
    }
    let m = mean(v);
    let half = t_quantile(0.5 + coverage / 2.0, (v.len() - 1) as f64) * std_err(v);
    Some((m, (m - half, m + half)))
}

/// mean(a) / mean(b) over paired values with Fieller's two-sided `coverage` interval: the ratios
/// r for which a paired t test of mean(a - r b) = 0 does not reject. `None` for fewer than two
/// pairs; the interval is `None` (unbounded) when mean(b) is not itself separated from 0. Exact
/// on bivariate normal data at any n (simulated in the tests).
pub fn fieller_ratio(a: &[f64], b: &[f64], coverage: f64) -> Option<(f64, Option<(f64, f64)>)> {
    let n = a.len().min(b.len());
    if n < 2 {
        return None;
    }
    let (a, b) = (&a[..n], &b[..n]);
    let (ma, mb) = (mean(a), mean(b));
    let cov = |x: &[f64], mx: f64, y: &[f64], my: f64| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (p - mx) * (q - my))
            .sum::<f64>()
            / (n - 1) as f64
    };
    let (saa, sbb, sab) = (cov(a, ma, a, ma), cov(b, mb, b, mb), cov(a, ma, b, mb));
    let t = t_quantile(0.5 + coverage / 2.0, (n - 1) as f64);
    let q = t * t / n as f64;
    // (ma - r mb)^2 <= q (saa - 2 r sab + r^2 sbb): A r^2 - 2 B r + C <= 0.
    let (qa, qb, qc) = (mb * mb - q * sbb, ma * mb - q * sab, ma * ma - q * saa);
    let interval = (qa > 0.0).then(|| {
        let root = (qb * qb - qa * qc).max(0.0).sqrt();
        ((qb - root) / qa, (qb + root) / qa)
    });
    Some((ma / mb, interval))
}

/// The one-sided p-value of a paired t test of mean(d) > 0 (`None` for fewer than two values;
/// without spread, 0 when the mean is positive and 1 otherwise).
pub fn p_above(d: &[f64]) -> Option<f64> {
    if d.len() < 2 {
        return None;
    }
    let (m, se) = (mean(d), std_err(d));
    Some(if se == 0.0 {
        if m > 0.0 { 0.0 } else { 1.0 }
    } else {
        1.0 - t_cdf(m / se, (d.len() - 1) as f64)
    })
}

/// Holm's step-down adjusted p-values of `p` (each compared with the family's alpha): the k-th
/// smallest becomes max over j <= k of min(1, (m - j + 1) p_(j)). Controls the family-wise
/// error rate at alpha under any dependence.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|a, b| p[*a].total_cmp(&p[*b]));
    let mut adjusted = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (k, i) in order.iter().enumerate() {
        running = running.max(((m - k) as f64 * p[*i]).min(1.0));
        adjusted[*i] = running;
    }
    adjusted
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// The share of `draws` simulated samples of `n` seeds whose interval contains the truth.
    fn coverage(n: usize, draws: usize, one: impl Fn(&mut ChaCha8Rng, usize) -> bool) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(0xc0e5);
        (0..draws).filter(|_| one(&mut rng, n)).count() as f64 / draws as f64
    }

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        StandardNormal.sample(rng)
    }

    /// Paired per-seed values like two methods' win rates: means 0.66 and 0.60, SD 0.03 and
    /// 0.02, correlation 0.5.
    fn pair(rng: &mut ChaCha8Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
        (0..n)
            .map(|_| {
                let (z1, z2) = (normal(rng), normal(rng));
                let b = 0.60 + 0.02 * z1;
                let a = 0.66 + 0.03 * (0.5 * z1 + 0.75f64.sqrt() * z2);
                (a, b)
            })
            .unzip()
    }

    #[test]
    fn intervals_cover_what_they_claim_at_three_and_five_seeds() {
        // Nominal 90%; required at least 88.5% (20,000 simulated experiments: the simulation's
        // own SE is 0.2%, so a rule built for 85% fails, as the t interval at 85% shows below).
        // Measured: t 90.1% and 90.0%, Fieller 90.0% and 89.6% at 3 and 5 seeds; the percentile
        // bootstrap over every resample (what the claims used before) 61.2% and 77.8%.
        for n in [3, 5] {
            let t = coverage(n, 20_000, |rng, n| {
                let v: Vec<f64> = (0..n).map(|_| 0.7 + 0.02 * normal(rng)).collect();
                let (_, (lo, hi)) = t_interval(&v, 0.9).unwrap();
                lo <= 0.7 && 0.7 <= hi
            });
            // The wrong rule this test must fail: the t interval built for 85%.
            let t85 = coverage(n, 20_000, |rng, n| {
                let v: Vec<f64> = (0..n).map(|_| 0.7 + 0.02 * normal(rng)).collect();
                let (_, (lo, hi)) = t_interval(&v, 0.85).unwrap();
                lo <= 0.7 && 0.7 <= hi
            });
            let fieller = coverage(n, 20_000, |rng, n| {
                let (a, b) = pair(rng, n);
                match fieller_ratio(&a, &b, 0.9).unwrap() {
                    (_, Some((lo, hi))) => lo <= 1.1 && 1.1 <= hi,
                    // Unbounded: contains the truth.
                    (_, None) => true,
                }
            });
            let bootstrap = coverage(n, 2_000, |rng, n| {
                let v: Vec<f64> = (0..n).map(|_| 0.7 + 0.02 * normal(rng)).collect();
                // Every one of the n^n resamples, nearest-rank 5% and 95% order statistics.
                let mut means: Vec<f64> = (0..n.pow(n as u32))
                    .map(|mut code| {
                        (0..n)
                            .map(|_| {
                                let i = code % n;
                                code /= n;
                                v[i]
                            })
                            .sum::<f64>()
                            / n as f64
                    })
                    .collect();
                means.sort_by(f64::total_cmp);
                let last = (means.len() - 1) as f64;
                let (lo, hi) = (
                    means[(0.05 * last).floor() as usize],
                    means[(0.95 * last).ceil() as usize],
                );
                lo <= 0.7 && 0.7 <= hi
            });
            println!(
                "{n} seeds: t {:.1}%, Fieller {:.1}%, percentile bootstrap {:.1}%",
                100.0 * t,
                100.0 * fieller,
                100.0 * bootstrap
            );
            assert!(t >= 0.885, "t interval at {n} seeds covers {t}");
            assert!(t85 < 0.885, "an 85% rule passes at {n} seeds: {t85}");
            assert!(
                fieller >= 0.885,
                "Fieller interval at {n} seeds covers {fieller}"
            );
            // Why the bootstrap is not used at these seed counts.
            assert!(
                bootstrap < 0.85,
                "bootstrap at {n} seeds covers {bootstrap}"
            );
        }
    }

    #[test]
    fn holm_adjusts_step_down() {
        // p = 0.01, 0.04, 0.03, 0.005 (m = 4): sorted 0.005, 0.01, 0.03, 0.04 -> 0.02, 0.03,
        // 0.06, 0.06 (the last held at the running maximum).
        let a = holm(&[0.01, 0.04, 0.03, 0.005]);
        let want = [0.03, 0.06, 0.06, 0.02];
        for (g, w) in a.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{a:?}");
        }
        assert_eq!(holm(&[0.5, 0.9]), vec![1.0, 1.0]);
        // d = (1, 2, 3): t = 2 / (1 / sqrt 3) = 3.4641 on 2 df, one-sided p = 0.03709.
        let p = p_above(&[1.0, 2.0, 3.0]).unwrap();
        assert!((p - 0.037_089).abs() < 1e-5, "{p}");
        assert_eq!(p_above(&[0.1, 0.1]), Some(0.0));
        assert_eq!(p_above(&[0.1]), None);
    }

    #[test]
    fn fieller_intervals_are_the_hand_computed_ones() {
        // a = (2, 4, 6), b = (1, 2, 3): the ratio is exactly 2 at every seed, so the interval
        // collapses to it.
        let (r, iv) = fieller_ratio(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0], 0.9).unwrap();
        let (lo, hi) = iv.unwrap();
        assert!((r - 2.0).abs() < 1e-12 && (lo - 2.0).abs() < 1e-9 && (hi - 2.0).abs() < 1e-9);
        // a = (1, 2), b = (1, 1): b has no spread, so the interval is the t interval of mean(a)
        // divided by 1: 1.5 +- t(0.95, 1) * 0.5 = 1.5 +- 3.1569.
        let (r, iv) = fieller_ratio(&[1.0, 2.0], &[1.0, 1.0], 0.9).unwrap();
        let (lo, hi) = iv.unwrap();
        let half = 6.313_751_5 * 0.5;
        assert!((r - 1.5).abs() < 1e-12);
        assert!((lo - (1.5 - half)).abs() < 1e-5 && (hi - (1.5 + half)).abs() < 1e-5);
        // A denominator not separated from 0: unbounded.
        let (_, iv) = fieller_ratio(&[1.0, 1.1, 0.9], &[0.1, -0.1, 0.05], 0.9).unwrap();
        assert!(iv.is_none());
        assert!(fieller_ratio(&[1.0], &[1.0], 0.9).is_none());
        let (m, (lo, hi)) = t_interval(&[1.0, 2.0, 3.0], 0.9).unwrap();
        // 2 +- t(0.95, 2) * 1 / sqrt(3) = 2 +- 2.919986 * 0.577350.
        assert!((m - 2.0).abs() < 1e-12 && (hi - lo - 2.0 * 2.919_986 * 0.577_350).abs() < 1e-5);
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // (p, df, quantile) from standard t tables.
        let table = [
            (0.975, 10.0, 2.228_139),
            (0.95, 5.0, 2.015_048),
            (0.995, 20.0, 2.845_340),
            (0.999, 30.0, 3.385_185),
            (0.8, 20.0, 0.859_964),
            (0.975, 1.0, 12.706_205),
            (0.9995, 22.0, 3.792_131),
        ];
        for (p, df, q) in table {
            let got = t_quantile(p, df);
            assert!((got - q).abs() < 2e-5, "t({p}, {df}) = {got}, table {q}");
            // The tables round to 1e-6: the CDF at the rounded value is within 1e-6 of p.
            assert!(
                (t_cdf(q, df) - p).abs() < 1e-6,
                "cdf({q}, {df}) = {}",
                t_cdf(q, df)
            );
            assert!((t_cdf(-q, df) - (1.0 - p)).abs() < 1e-6);
        }
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
    }

    #[test]
    fn pooled_standard_error_is_the_textbook_one() {
        let a = [1.0, 2.0, 3.0];
        let b = [2.0, 4.0, 6.0, 8.0];
        // ss(a) = 2, ss(b) = 20, pooled = 22 / 5, se = sqrt(4.4 * (1/3 + 1/4)).
        let (se, df) = pooled_diff_se(&a, &b);
        assert_eq!(df, 5.0);
        assert!((se - (4.4f64 * (1.0 / 3.0 + 0.25)).sqrt()).abs() < 1e-12);
        assert!((std_err(&b) - (20.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-12);
    }
}
