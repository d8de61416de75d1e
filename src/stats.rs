//! The few statistics the regression gate needs: Student's t distribution (CDF and quantiles)
//! and means, standard deviations and two-sample standard errors of per-seed values.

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
/// [`t_cdf`] to 1e-10).
pub fn t_quantile(p: f64, df: f64) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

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
