//! The SIMD batch kernel: `L::WIDTH` campaign lanes stepped together, one
//! per SIMD lane.
//!
//! The step is `sim::platoon_sim::Platoons<L>::step`, the loop the scalar
//! `PlatoonSim` runs too, over [`super::lanes::Lanes`] (or the baseline
//! build's [`super::lanes::SoftLanes`]), so every lane reproduces the
//! scalar run bit for bit (tested in `tests/it/simd_parity.rs`). This module
//! adds what a batch needs around it: the lanes' inputs from a campaign's
//! draws ([`BatchConfig::lane_inputs`]), the floating-point mode, and each
//! lane's [`LaneMetrics`], taken when it diverges or at the horizon.

use crate::engine::{BatchConfig, Lane, LaneMetrics};
use crate::lane::LaneReal;
use crate::model::vehicle::X;
use crate::sim::observer::{LaneRecord, StepObserver};
use crate::sim::platoon_sim::Platoons;
use crate::sim::riders::DiagnosisRiders;

/// Up to `L::WIDTH` lanes of one batch configuration, stepped together.
pub struct Batch<L: LaneReal> {
    p: Platoons<L>,
    /// The ROC's shadows and the false-alarm scale, where the batch asks
    /// for them (without, the step runs with `()`: no work of theirs).
    riders: DiagnosisRiders<L>,
    /// Lanes that carry a real run (the rest repeat the last one).
    active: usize,
    /// Metrics of lanes that diverged, taken when they did.
    finished: Vec<Option<LaneMetrics>>,
}

/// Bytes of the per-vehicle arrays a step reads and writes, per lane: the
/// state a vehicle-step touches (all of it L1/L2-resident).
pub fn bytes_per_vehicle_step<L: LaneReal>() -> usize {
    crate::sim::platoon_sim::bytes_per_vehicle_step::<L>()
}

impl<L: LaneReal> Batch<L> {
    /// A batch of `lanes` (1 to `L::WIDTH`) of `cfg`.
    ///
    /// # Panics
    /// With `cfg.track_false_alarm_scale` and a debounce that
    /// `sim::false_alarm::FalseAlarmScale::new` refuses (`CpuBackend`
    /// checks it).
    pub fn new(cfg: &BatchConfig, lanes: &[Lane]) -> Self {
        let inputs: Vec<_> = lanes.iter().map(|l| cfg.lane_inputs(l)).collect();
        let p = Platoons::new(&cfg.template, &inputs);
        let mut riders = DiagnosisRiders::default();
        if cfg.track_false_alarm_scale {
            riders
                .track_false_alarm_scale(&p.lane_thresholds(), p.vehicles())
                .expect("a debounce the false-alarm scale tracks");
        }
        if !cfg.roc_scales.is_empty() {
            riders
                .track_roc(&p.lane_thresholds(), p.vehicles(), &cfg.roc_scales)
                .expect("ROC scales the shadow diagnosers take");
        }
        Batch {
            p,
            riders,
            active: lanes.len(),
            finished: vec![None; L::WIDTH],
        }
    }

    /// Runs every lane to the horizon; the metrics of the real lanes.
    #[inline(always)]
    pub fn run(mut self) -> Vec<LaneMetrics> {
        // the kernel sets its own floating-point mode: no caller can forget it
        let _ftz = super::FlushDenormals::new();
        if self.riders.is_empty() {
            // the step loop with nothing riding on it
            self.run_with(&mut ())
        } else {
            let mut riders = std::mem::take(&mut self.riders);
            self.run_with(&mut riders)
        }
    }

    /// [`Self::run`] with `obs` observing every step.
    #[inline(always)]
    fn run_with<O: StepObserver<L> + LaneRecord>(&mut self, obs: &mut O) -> Vec<LaneMetrics> {
        for _ in 0..self.p.total_steps() {
            if self.p.step(obs) {
                self.finish_diverged(obs);
            }
            if self.finished[..self.active].iter().all(|f| f.is_some()) {
                break;
            }
        }
        (0..self.active)
            .map(|l| {
                self.finished[l]
                    .take()
                    .unwrap_or_else(|| self.metrics(obs, l, false))
            })
            .collect()
    }

    /// The metrics of the lanes that diverged at this step.
    #[inline(never)]
    fn finish_diverged(&mut self, obs: &impl LaneRecord) {
        for l in 0..L::WIDTH {
            if self.p.diverged(l) && self.finished[l].is_none() {
                self.finished[l] = Some(self.metrics(obs, l, true));
            }
        }
    }

    fn metrics(&self, obs: &impl LaneRecord, l: usize, diverged: bool) -> LaneMetrics {
        LaneMetrics {
            false_alarm_scale: obs.false_alarm_scale(l),
            roc_declared_t: obs.roc_declared_t(l),
            ..LaneMetrics::from_supervisor(
                self.p.supervisor(l),
                self.p.vehicles(),
                (0..self.p.vehicles())
                    .map(|v| self.p.exact(v, X, l) - self.p.x_start(v))
                    .collect(),
                diverged,
                self.p.string(l),
            )
        }
    }
}
