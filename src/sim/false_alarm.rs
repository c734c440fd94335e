//! The calibration's statistic, each lane's false-alarm scale: a
//! [`StepObserver`] of the diagnosis, off the step loop unless a run asks
//! for it (`PlatoonSim::track_false_alarm_scale`, `campaign calibrate`).

use super::observer::{Diagnosis, StepObserver};
use crate::fdi::Thresholds;
use crate::lane::LaneReal;
use crate::Invalid;

/// Most debounce samples [`FalseAlarmScale::new`] takes.
pub const MAX_TRACKED_DEBOUNCE: u32 = 64;

/// The threshold scale at which a lane's run would first raise a false
/// alarm: per lane, the largest over its diagnosed wheels and over every
/// window of `debounce` consecutive diagnosis samples of the window's
/// smallest `q = max(|r1| / t1, |r2| / t2)` (a NaN residual: `q = inf`).
/// With both thresholds scaled by `s`, a wheel is declared faulty exactly
/// where some window has all its `q > s`, so the run raises an alarm at
/// scale `s` iff its scale is `> s` (as long as the residuals do not depend
/// on the thresholds: policy `none`). It sees each sample after the acting
/// decision ([`StepObserver::decided`]): a wheel freed or a vehicle removed
/// at a sample is not fed that sample.
#[derive(Debug, Clone)]
pub struct FalseAlarmScale {
    debounce: usize,
    vehicles: usize,
    /// `(t1, t2)` per lane.
    thresholds: Vec<(f64, f64)>,
    /// The last `debounce` values of `q` per lane, vehicle and wheel.
    ring: Vec<f64>,
    /// Diagnosis samples fed, per lane and vehicle (a window across a
    /// command jump is not fed: `JUMP_MASK_V`).
    samples: Vec<u64>,
    scale: Vec<f64>,
}

/// `q = max(|r1| / t1, |r2| / t2)` of one sample; `inf` where a residual
/// is NaN (incoherent at every threshold), `|r| / 0 = inf` for `r != 0`.
pub fn threshold_ratio(r1: f64, r2: f64, t1: f64, t2: f64) -> f64 {
    let ratio = |r: f64, t: f64| {
        if r.is_nan() {
            f64::INFINITY
        } else if r == 0.0 {
            0.0
        } else {
            r.abs() / t
        }
    };
    ratio(r1, t1).max(ratio(r2, t2))
}

impl FalseAlarmScale {
    /// The false-alarm scale of lanes with thresholds `lanes` (one per
    /// lane) on `vehicles` vehicles. A debounce above
    /// [`MAX_TRACKED_DEBOUNCE`], or lanes with different debounce counts, are
    /// refused.
    pub fn new(lanes: &[Thresholds], vehicles: usize) -> Result<Self, Invalid> {
        let d = lanes.iter().map(|t| t.debounce.max(1)).max().unwrap_or(1);
        if d > MAX_TRACKED_DEBOUNCE {
            return Err(Invalid::new(
                "fdi.debounce",
                format!(
                    "debounce {d} is more than the {MAX_TRACKED_DEBOUNCE} samples the false-alarm scale tracks"
                ),
            ));
        }
        if lanes.iter().any(|t| t.debounce.max(1) != d) {
            return Err(Invalid::new(
                "fdi.debounce",
                "the lanes' debounce counts differ",
            ));
        }
        let d = d as usize;
        Ok(FalseAlarmScale {
            debounce: d,
            vehicles,
            thresholds: lanes.iter().map(|t| (t.r1, t.r2)).collect(),
            ring: vec![0.0; lanes.len() * vehicles * 4 * d],
            samples: vec![0; lanes.len() * vehicles],
            scale: vec![0.0; lanes.len()],
        })
    }

    /// Lane `l`'s false-alarm scale so far.
    pub fn scale(&self, l: usize) -> f64 {
        self.scale[l]
    }
}

impl<L: LaneReal> StepObserver<L> for FalseAlarmScale {
    /// Feeds vehicle `d.v`'s residuals, as each lane's supervisor saw them
    /// (in `f64`), to the lanes that judged them.
    #[inline(never)]
    fn decided(&mut self, d: &Diagnosis<L>) {
        let (n, v, dd) = (self.vehicles, d.v, self.debounce);
        for l in 0..L::WIDTH {
            if !d.judged(l) {
                continue;
            }
            let (t1, t2) = self.thresholds[l];
            let fed = &mut self.samples[l * n + v];
            let slot = (*fed % dd as u64) as usize;
            let full = *fed + 1 >= dd as u64;
            *fed += 1;
            for j in 0..4 {
                if d.freed[j][l] {
                    continue;
                }
                let (r1, r2) = d.residuals[j];
                let q = threshold_ratio(r1.lane_f64(l), r2.lane_f64(l), t1, t2);
                let base = ((l * n + v) * 4 + j) * dd;
                let ring = &mut self.ring[base..base + dd];
                ring[slot] = q;
                if full {
                    let m = ring.iter().copied().fold(f64::INFINITY, f64::min);
                    self.scale[l] = self.scale[l].max(m);
                }
            }
        }
    }
}
