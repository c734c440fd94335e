//! What rides on the step loop without acting on it: [`StepObserver`]s.
//!
//! [`super::Platoons`] is the model plus the acting diagnoser; an observer
//! sees each vehicle's RK4 step (the energy audit of a scenario) and each
//! vehicle's diagnosis sample ([`Diagnosis`]: the ROC's shadow diagnosers,
//! [`super::roc_shadows::RocShadows`], and the calibration's false-alarm
//! scale, [`super::false_alarm::FalseAlarmScale`]). The step is generic over
//! the observer: with `()` it compiles to the loop without them, and an
//! observer changes no bit of the run (it reads, it never writes what the
//! model or the acting diagnoser reads).

use crate::lane::{LaneReal, Mask};
use crate::model::vehicle::{VehicleConsts, VehicleInputs, NS};

/// Vehicle `v`'s diagnosis sample at time `t`, along the lanes: its
/// wheels' residuals and what the acting diagnoser does not judge.
pub struct Diagnosis<'a, L: LaneReal> {
    pub v: usize,
    pub t: f64,
    /// `(r1, r2)` per wheel.
    pub residuals: &'a [(L, L); 4],
    /// Freed wheels, and whether the vehicle is removed, per lane.
    pub freed: &'a [Mask<L>; 4],
    pub removed: &'a Mask<L>,
    /// The window spans a command jump (`crate::fdi::JUMP_MASK_V`): not judged.
    pub masked: &'a Mask<L>,
    /// Lanes whose state went non-finite.
    pub diverged: &'a Mask<L>,
}

impl<L: LaneReal> Diagnosis<'_, L> {
    /// Whether the vehicle is judged in lane `l` (not diverged, removed or
    /// masked).
    #[inline(always)]
    pub fn judged(&self, l: usize) -> bool {
        !(self.diverged[l] | self.removed[l] | self.masked[l])
    }
    /// Whether wheel `j` is diagnosed in lane `l` (judged, and not freed).
    #[inline(always)]
    pub fn diagnosed(&self, l: usize, j: usize) -> bool {
        self.judged(l) & !self.freed[j][l]
    }
}

/// What is observed of the step: around each vehicle's RK4 step (the
/// energy audit of a scenario), and each vehicle's diagnosis sample, before
/// and after the acting decision on it. Every method does nothing by
/// default; `()` observes nothing.
pub trait StepObserver<L: LaneReal> {
    #[inline(always)]
    fn before(&mut self, _c: &VehicleConsts<L>, _inp: &VehicleInputs<L>, _s: &[L; NS]) {}
    #[inline(always)]
    fn after(&mut self, _c: &VehicleConsts<L>, _inp: &VehicleInputs<L>, _s: &[L; NS]) {}
    /// Vehicle `d.v`'s sample, before the acting decision changes what is
    /// diagnosed.
    #[inline(always)]
    fn diagnosis(&mut self, _d: &Diagnosis<L>) {}
    /// The same sample after the acting decision (with the configuration
    /// it took).
    #[inline(always)]
    fn decided(&mut self, _d: &Diagnosis<L>) {}
}

impl<L: LaneReal> StepObserver<L> for () {}

impl<L: LaneReal, O: StepObserver<L>> StepObserver<L> for Option<O> {
    #[inline(always)]
    fn before(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        if let Some(o) = self {
            o.before(c, inp, s);
        }
    }
    #[inline(always)]
    fn after(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        if let Some(o) = self {
            o.after(c, inp, s);
        }
    }
    #[inline(always)]
    fn diagnosis(&mut self, d: &Diagnosis<L>) {
        if let Some(o) = self {
            o.diagnosis(d);
        }
    }
    #[inline(always)]
    fn decided(&mut self, d: &Diagnosis<L>) {
        if let Some(o) = self {
            o.decided(d);
        }
    }
}

impl<L: LaneReal, O: StepObserver<L> + ?Sized> StepObserver<L> for &mut O {
    #[inline(always)]
    fn before(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        (**self).before(c, inp, s);
    }
    #[inline(always)]
    fn after(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        (**self).after(c, inp, s);
    }
    #[inline(always)]
    fn diagnosis(&mut self, d: &Diagnosis<L>) {
        (**self).diagnosis(d);
    }
    #[inline(always)]
    fn decided(&mut self, d: &Diagnosis<L>) {
        (**self).decided(d);
    }
}

impl<L: LaneReal, O: StepObserver<L> + ?Sized> StepObserver<L> for Box<O> {
    #[inline(always)]
    fn before(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        (**self).before(c, inp, s);
    }
    #[inline(always)]
    fn after(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        (**self).after(c, inp, s);
    }
    #[inline(always)]
    fn diagnosis(&mut self, d: &Diagnosis<L>) {
        (**self).diagnosis(d);
    }
    #[inline(always)]
    fn decided(&mut self, d: &Diagnosis<L>) {
        (**self).decided(d);
    }
}

/// Both, `A` first.
impl<L: LaneReal, A: StepObserver<L>, B: StepObserver<L>> StepObserver<L> for (A, B) {
    #[inline(always)]
    fn before(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        self.0.before(c, inp, s);
        self.1.before(c, inp, s);
    }
    #[inline(always)]
    fn after(&mut self, c: &VehicleConsts<L>, inp: &VehicleInputs<L>, s: &[L; NS]) {
        self.0.after(c, inp, s);
        self.1.after(c, inp, s);
    }
    #[inline(always)]
    fn diagnosis(&mut self, d: &Diagnosis<L>) {
        self.0.diagnosis(d);
        self.1.diagnosis(d);
    }
    #[inline(always)]
    fn decided(&mut self, d: &Diagnosis<L>) {
        self.0.decided(d);
        self.1.decided(d);
    }
}

/// What a run's diagnosis observers recorded of lane `l`, for its
/// `engine::LaneMetrics`: NaN and nothing where nothing is observed (`()`).
pub trait LaneRecord {
    /// Lane `l`'s false-alarm scale so far (NaN where it is not tracked).
    #[inline(always)]
    fn false_alarm_scale(&self, _l: usize) -> f64 {
        f64::NAN
    }
    /// Lane `l`'s shadow declaration times, `[level][vehicle][wheel]`
    /// (NaN: never; empty where no ROC is tracked).
    #[inline(always)]
    fn roc_declared_t(&self, _l: usize) -> Vec<Vec<[f64; 4]>> {
        Vec::new()
    }
}

impl LaneRecord for () {}
