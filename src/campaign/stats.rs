//! Statistics of a campaign: Wilson score intervals, exact quantiles, and the
//! paired comparison of two policies on the same draws (McNemar).

use serde::Serialize;

/// z of a two-sided 95 % interval.
pub const Z95: f64 = 1.959963984540054;

/// A proportion `k / n` with its 95 % Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Proportion {
    pub k: u64,
    pub n: u64,
    pub rate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

/// Wilson score interval of `k` successes in `n` trials at normal quantile `z`.
pub fn wilson(k: u64, n: u64, z: f64) -> Proportion {
    if n == 0 {
        return Proportion {
            k,
            n,
            rate: f64::NAN,
            ci_low: f64::NAN,
            ci_high: f64::NAN,
        };
    }
    let nf = n as f64;
    let p = k as f64 / nf;
    let z2 = z * z;
    let denom = 1.0 + z2 / nf;
    let centre = (p + z2 / (2.0 * nf)) / denom;
    let half = z * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt() / denom;
    Proportion {
        k,
        n,
        rate: p,
        ci_low: (centre - half).max(0.0),
        ci_high: (centre + half).min(1.0),
    }
}

/// Quantile `q` of sorted values, linear interpolation between order
/// statistics (Hyndman & Fan type 7, numpy's default).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Mean and quantiles of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Distribution {
    pub n: u64,
    pub mean: f64,
    pub p05: f64,
    pub p50: f64,
    pub p95: f64,
}

pub fn distribution(values: &mut [f64]) -> Distribution {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let mean = if n == 0 {
        f64::NAN
    } else {
        values.iter().sum::<f64>() / n as f64
    };
    Distribution {
        n: n as u64,
        mean,
        p05: quantile_sorted(values, 0.05),
        p50: quantile_sorted(values, 0.50),
        p95: quantile_sorted(values, 0.95),
    }
}

/// Paired comparison of policy A against policy B on the same runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Paired {
    /// Runs compared (both not diverged).
    pub n: u64,
    /// A succeeded where B failed.
    pub a_only: u64,
    /// B succeeded where A failed.
    pub b_only: u64,
    /// Success rate of A minus that of B.
    pub difference: f64,
    /// 95 % interval of the difference (Wald interval for paired proportions).
    pub ci_low: f64,
    pub ci_high: f64,
    /// McNemar's exact (binomial) two-sided p-value.
    pub mcnemar_p: f64,
}

/// `ln C(n, k)`.
fn ln_choose(n: u64, k: u64) -> f64 {
    ln_factorial(n) - ln_factorial(k) - ln_factorial(n - k)
}

fn ln_factorial(n: u64) -> f64 {
    // exact sum below 256, Stirling-de Moivre series above (error < 1e-12)
    if n < 256 {
        (2..=n).map(|i| (i as f64).ln()).sum()
    } else {
        let x = n as f64;
        x * x.ln() - x + 0.5 * (2.0 * std::f64::consts::PI * x).ln() + 1.0 / (12.0 * x)
            - 1.0 / (360.0 * x.powi(3))
    }
}

/// Exact two-sided McNemar p-value for discordant counts `b`, `c`:
/// `min(1, 2 P[X <= min(b, c)])` with `X ~ Binomial(b + c, 1/2)`.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let m = b + c;
    if m == 0 {
        return 1.0;
    }
    let k = b.min(c);
    let ln_half_m = -(m as f64) * std::f64::consts::LN_2;
    let tail: f64 = (0..=k).map(|i| (ln_choose(m, i) + ln_half_m).exp()).sum();
    (2.0 * tail).min(1.0)
}

/// Paired difference of success rates from the discordant counts.
pub fn paired(n: u64, a_only: u64, b_only: u64) -> Paired {
    let nf = n as f64;
    let d = (a_only as f64 - b_only as f64) / nf;
    // var(d) = [(b + c) - (b - c)^2 / n] / n^2
    let var = ((a_only + b_only) as f64 - (a_only as f64 - b_only as f64).powi(2) / nf) / (nf * nf);
    let half = Z95 * var.max(0.0).sqrt();
    Paired {
        n,
        a_only,
        b_only,
        difference: d,
        ci_low: (d - half).max(-1.0),
        ci_high: (d + half).min(1.0),
        mcnemar_p: mcnemar_exact(a_only, b_only),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_hand_computed() {
        // k = 8, n = 10: centre (0.8 + 1.9208/10) / 1.38415 = 0.71674,
        // half 1.95996 sqrt(0.016 + 0.0096040) / 1.38415 = 0.22657
        let p = wilson(8, 10, Z95);
        assert!((p.ci_low - 0.490162).abs() < 1e-5, "{}", p.ci_low);
        assert!((p.ci_high - 0.943318).abs() < 1e-5, "{}", p.ci_high);
        // all successes: upper bound 1, lower n / (n + z^2)
        let p = wilson(20, 20, Z95);
        assert_eq!(p.ci_high, 1.0);
        assert!((p.ci_low - 20.0 / (20.0 + Z95 * Z95)).abs() < 1e-12);
        let p = wilson(0, 5, Z95);
        assert_eq!(p.ci_low, 0.0);
        assert!((p.ci_high - 0.434482).abs() < 1e-5, "{}", p.ci_high);
    }

    #[test]
    fn mcnemar_hand_computed() {
        // b = 1, c = 9: 2 * (1 + 10) / 1024 = 0.021484375
        assert!((mcnemar_exact(1, 9) - 0.021484375).abs() < 1e-12);
        assert!((mcnemar_exact(9, 1) - 0.021484375).abs() < 1e-12);
        // b = c: p = 1
        assert_eq!(mcnemar_exact(5, 5), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // b = 0, c = 6: 2 / 64
        assert!((mcnemar_exact(0, 6) - 0.03125).abs() < 1e-12);
        // large counts go through Stirling: b = 300, c = 300 -> 1
        assert!((mcnemar_exact(300, 300) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn paired_difference() {
        let p = paired(100, 10, 2);
        assert!((p.difference - 0.08).abs() < 1e-12);
        // var = (12 - 64/100) / 100^2 = 0.001136
        let half = Z95 * 0.001136f64.sqrt();
        assert!((p.ci_high - (0.08 + half)).abs() < 1e-12);
    }

    #[test]
    fn quantiles_type_7() {
        let mut v = vec![4.0, 1.0, 3.0, 2.0, 5.0];
        let d = distribution(&mut v);
        assert_eq!(d.p50, 3.0);
        assert!((d.p05 - 1.2).abs() < 1e-12);
        assert!((d.p95 - 4.8).abs() < 1e-12);
        assert_eq!(d.mean, 3.0);
    }
}
