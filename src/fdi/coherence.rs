//! Thresholds, the binary coherence vector and the wheel-level decision.

use serde::{Deserialize, Serialize};

/// Residual thresholds: a coherence bit is 1 while `|r| > threshold`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Thresholds {
    /// Threshold of `r1` (ARR1, volts).
    pub r1: f64,
    /// Threshold of `r2` (ARR2, newton metres).
    pub r2: f64,
    /// A wheel is declared faulty after this many consecutive samples with a bit set.
    pub debounce: u32,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds {
            r1: 1.0,
            r2: 0.5,
            debounce: 1,
        }
    }
}

/// The coherence vector of one wheel: `[bit(r1), bit(r2)]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoherenceVector(pub [bool; 2]);

impl CoherenceVector {
    #[inline(always)]
    pub fn evaluate(r1: f64, r2: f64, th: &Thresholds) -> Self {
        // a non-finite residual is incoherent too
        let incoherent = |r: f64, t: f64| r.is_nan() || r.abs() > t;
        CoherenceVector([incoherent(r1, th.r1), incoherent(r2, th.r2)])
    }
    pub fn any(self) -> bool {
        self.0[0] || self.0[1]
    }
}

/// Debounced, latched decision "this wheel is faulty".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WheelDecision {
    pub consecutive: u32,
    pub faulty: bool,
}

impl WheelDecision {
    /// Feeds one sample; returns true when the wheel is declared faulty now.
    #[inline(always)]
    pub fn update(&mut self, cv: CoherenceVector, debounce: u32) -> bool {
        if self.faulty {
            return false;
        }
        if cv.any() {
            self.consecutive += 1;
        } else {
            self.consecutive = 0;
        }
        if self.consecutive >= debounce.max(1) {
            self.faulty = true;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn debounce_needs_consecutive_samples() {
        let th = Thresholds {
            debounce: 3,
            ..Default::default()
        };
        let hi = CoherenceVector::evaluate(2.0 * th.r1, 0.0, &th);
        let lo = CoherenceVector::evaluate(0.1 * th.r1, 0.0, &th);
        let mut d = WheelDecision::default();
        assert!(!d.update(hi, 3));
        assert!(!d.update(hi, 3));
        assert!(!d.update(lo, 3));
        assert!(!d.update(hi, 3));
        assert!(!d.update(hi, 3));
        assert!(d.update(hi, 3));
        assert!(d.faulty);
        assert!(!d.update(hi, 3), "latched: declared once");
    }

    #[test]
    fn nan_is_incoherent() {
        let cv = CoherenceVector::evaluate(f64::NAN, 0.0, &Thresholds::default());
        assert!(cv.0[0]);
    }
}
