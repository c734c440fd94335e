//! Statistics of a campaign: Wilson score intervals, the normal quantile,
//! exact quantiles, and the paired comparison of two policies on the same
//! draws (McNemar).

use serde::Serialize;
use std::collections::BTreeMap;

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

/// The standard normal quantile `Phi^-1(p)`, `0 < p < 1` (Acklam's rational
/// approximation, relative error below 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    assert!(p > 0.0 && p < 1.0, "normal_quantile({p})");
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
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

/// A sample kept in memory bounded independently of its size: the values
/// themselves up to [`Sample::EXACT_CAP`] (exact type-7 quantiles), beyond
/// that a logarithmic histogram whose bucket representatives are within a
/// relative error [`Sample::REL_ERR`] of every value they stand for (the
/// DDSketch construction). The count and the mean are always exact (the sum
/// is taken in insertion order, so a merge that replays the rows in run order
/// reproduces it bit for bit).
#[derive(Debug, Clone)]
pub struct Sample {
    n: u64,
    sum: f64,
    /// `Some` while exact.
    values: Option<Vec<f64>>,
    /// Bucket index -> count, for positive and (by magnitude) negative values.
    pos: BTreeMap<i32, u64>,
    neg: BTreeMap<i32, u64>,
    zeros: u64,
    nans: u64,
}

impl Sample {
    /// Values kept exactly (512 KiB of `f64`).
    pub const EXACT_CAP: usize = 1 << 16;
    /// Relative error of a quantile once the sample is bucketed.
    pub const REL_ERR: f64 = 5e-4;

    pub fn new() -> Self {
        Sample {
            n: 0,
            sum: 0.0,
            values: Some(Vec::new()),
            pos: BTreeMap::new(),
            neg: BTreeMap::new(),
            zeros: 0,
            nans: 0,
        }
    }

    pub fn len(&self) -> u64 {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Whether the quantiles are exact.
    pub fn is_exact(&self) -> bool {
        self.values.is_some()
    }

    fn gamma() -> f64 {
        (1.0 + Self::REL_ERR) / (1.0 - Self::REL_ERR)
    }

    fn bucket(&mut self, x: f64) {
        if x.is_nan() {
            self.nans += 1;
        } else if x == 0.0 {
            self.zeros += 1;
        } else {
            let k = (x.abs().ln() / Self::gamma().ln()).ceil() as i32;
            *(if x > 0.0 {
                &mut self.pos
            } else {
                &mut self.neg
            })
            .entry(k)
            .or_default() += 1;
        }
    }

    /// The value a bucket stands for: within `REL_ERR` of all its members.
    fn representative(k: i32) -> f64 {
        let g = Self::gamma();
        2.0 * g.powi(k) / (g + 1.0)
    }

    pub fn push(&mut self, x: f64) {
        self.n += 1;
        self.sum += x;
        match &mut self.values {
            Some(v) if v.len() < Self::EXACT_CAP => v.push(x),
            Some(_) => {
                for y in self.values.take().unwrap_or_default() {
                    self.bucket(y);
                }
                self.bucket(x);
            }
            None => self.bucket(x),
        }
    }

    /// `(value, count)` in increasing order (NaN last): the values
    /// themselves, or the buckets' representatives.
    pub fn weighted(&self) -> Vec<(f64, u64)> {
        if let Some(v) = &self.values {
            let mut v = v.clone();
            v.sort_by(f64::total_cmp);
            return v.into_iter().map(|x| (x, 1)).collect();
        }
        let mut out: Vec<(f64, u64)> = self
            .neg
            .iter()
            .rev()
            .map(|(&k, &c)| (-Self::representative(k), c))
            .collect();
        if self.zeros > 0 {
            out.push((0.0, self.zeros));
        }
        out.extend(self.pos.iter().map(|(&k, &c)| (Self::representative(k), c)));
        if self.nans > 0 {
            out.push((f64::NAN, self.nans));
        }
        out
    }

    /// The value of order statistic `i` (0-based) of the weighted list.
    fn order_statistic(w: &[(f64, u64)], i: u64) -> f64 {
        let mut seen = 0;
        for &(x, c) in w {
            seen += c;
            if i < seen {
                return x;
            }
        }
        f64::NAN
    }

    /// Quantiles `qs`, type 7 (exact while [`Sample::is_exact`]), from one
    /// sort of the values or one pass over the buckets.
    pub fn quantiles<const K: usize>(&self, qs: [f64; K]) -> [f64; K] {
        if let Some(v) = &self.values {
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            return qs.map(|q| quantile_sorted(&sorted, q));
        }
        let w = self.weighted();
        qs.map(|q| {
            let h = (self.n - 1) as f64 * q.clamp(0.0, 1.0);
            let lo = h.floor() as u64;
            let hi = (lo + 1).min(self.n - 1);
            let (a, b) = (Self::order_statistic(&w, lo), Self::order_statistic(&w, hi));
            a + (h - lo as f64) * (b - a)
        })
    }

    /// Quantile `q`, type 7 (exact while [`Sample::is_exact`]).
    pub fn quantile(&self, q: f64) -> f64 {
        self.quantiles([q])[0]
    }

    pub fn distribution(&self) -> Distribution {
        let [p05, p50, p95] = self.quantiles([0.05, 0.50, 0.95]);
        Distribution {
            n: self.n,
            mean: if self.n == 0 {
                f64::NAN
            } else {
                self.sum / self.n as f64
            },
            p05,
            p50,
            p95,
        }
    }
}

impl Default for Sample {
    fn default() -> Self {
        Sample::new()
    }
}

/// Paired comparison of policy A against policy B on the same runs: of an
/// event (success, or a fault-attributable failure), how often it happened
/// to one policy only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Paired {
    /// Runs compared (both not diverged).
    pub n: u64,
    /// The event happened to A and not to B (for success: A succeeded
    /// where B failed).
    pub a_only: u64,
    /// The event happened to B and not to A.
    pub b_only: u64,
    /// The event's rate of A minus that of B.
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

/// Paired difference of two rates (of success, or of failure) from the discordant counts.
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
    fn normal_quantiles() {
        for (p, z) in [
            (0.5, 0.0),
            (0.95, 1.6448536269514722),
            (0.975, 1.959963984540054),
            (0.99, 2.3263478740408408),
            (0.999, 3.090232306167813),
            (0.01, -2.3263478740408408),
            (0.6, 0.2533471031357997),
        ] {
            let got = normal_quantile(p);
            assert!(
                (got - z).abs() <= 1.2e-9 * z.abs() + 1e-12,
                "Phi^-1({p}) = {got}, expected {z}"
            );
        }
    }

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
    fn a_sample_is_exact_then_bounded() {
        let mut v = vec![4.0, 1.0, 3.0, 2.0, 5.0];
        let mut s = Sample::new();
        for &x in &v {
            s.push(x);
        }
        let d = distribution(&mut v);
        assert_eq!(s.distribution(), d);
        // past the cap: bounded memory, quantiles within REL_ERR of the exact ones
        let n = 3 * Sample::EXACT_CAP;
        let xs: Vec<f64> = (0..n)
            .map(|i| 0.3 + ((i as f64 * 0.618_034).fract()).powi(3) * 0.9)
            .collect();
        let mut s = Sample::new();
        for &x in &xs {
            s.push(x);
        }
        assert!(!s.is_exact());
        assert!(s.pos.len() < 10_000, "{} buckets", s.pos.len());
        let mut sorted = xs.clone();
        sorted.sort_by(f64::total_cmp);
        for q in [0.0, 0.05, 0.5, 0.95, 1.0] {
            let exact = quantile_sorted(&sorted, q);
            let approx = s.quantile(q);
            assert!(
                (approx - exact).abs() <= Sample::REL_ERR * exact.abs() + 1e-12,
                "q {q}: {approx} vs {exact}"
            );
        }
        let mean = xs.iter().sum::<f64>() / n as f64;
        assert!((s.distribution().mean - mean).abs() < 1e-12);
        // signs, zeros and NaN keep their order
        let mut s = Sample::new();
        for i in 0..(Sample::EXACT_CAP + 10) {
            s.push(match i % 4 {
                0 => -2.0,
                1 => 0.0,
                _ => 3.0,
            });
        }
        assert!((s.quantile(0.0) + 2.0).abs() <= 2.0 * Sample::REL_ERR);
        assert_eq!(s.quantile(0.4), 0.0);
        assert!((s.quantile(1.0) - 3.0).abs() <= 3.0 * Sample::REL_ERR);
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
