//! The diagnosis observers a campaign's run may carry
//! ([`DiagnosisRiders`]): the ROC's shadow diagnosers and the calibration's
//! false-alarm scale, each off by default.

use super::false_alarm::FalseAlarmScale;
use super::observer::{Diagnosis, LaneRecord, StepObserver};
use super::roc_shadows::RocShadows;
use crate::fdi::Thresholds;
use crate::lane::LaneReal;
use crate::Invalid;

/// The diagnosis observers a campaign's run may carry: the ROC's shadow
/// diagnosers and the false-alarm scale, each off (`None`) by default.
#[derive(Clone)]
pub struct DiagnosisRiders<L: LaneReal> {
    pub roc: Option<Box<RocShadows<L>>>,
    pub false_alarm: Option<FalseAlarmScale>,
}

impl<L: LaneReal> Default for DiagnosisRiders<L> {
    fn default() -> Self {
        DiagnosisRiders {
            roc: None,
            false_alarm: None,
        }
    }
}

impl<L: LaneReal> DiagnosisRiders<L> {
    /// Whether neither rides (the step then runs with `()`).
    pub fn is_empty(&self) -> bool {
        self.roc.is_none() && self.false_alarm.is_none()
    }
    /// Shadow diagnosers at threshold `scales` of each lane's thresholds
    /// (`lanes`, one per lane of `L`) on `vehicles` vehicles
    /// ([`RocShadows::new`]).
    pub fn track_roc(
        &mut self,
        lanes: &[Thresholds],
        vehicles: usize,
        scales: &[f64],
    ) -> Result<(), Invalid> {
        self.roc = Some(Box::new(RocShadows::new(lanes, vehicles, scales)?));
        Ok(())
    }
    /// Each lane's false-alarm scale ([`FalseAlarmScale::new`]).
    pub fn track_false_alarm_scale(
        &mut self,
        lanes: &[Thresholds],
        vehicles: usize,
    ) -> Result<(), Invalid> {
        self.false_alarm = Some(FalseAlarmScale::new(lanes, vehicles)?);
        Ok(())
    }
}

impl<L: LaneReal> StepObserver<L> for DiagnosisRiders<L> {
    #[inline(always)]
    fn diagnosis(&mut self, d: &Diagnosis<L>) {
        self.roc.diagnosis(d);
    }
    #[inline(always)]
    fn decided(&mut self, d: &Diagnosis<L>) {
        <Option<FalseAlarmScale> as StepObserver<L>>::decided(&mut self.false_alarm, d);
    }
}

impl<L: LaneReal> LaneRecord for DiagnosisRiders<L> {
    fn false_alarm_scale(&self, l: usize) -> f64 {
        self.false_alarm.as_ref().map_or(f64::NAN, |f| f.scale(l))
    }
    fn roc_declared_t(&self, l: usize) -> Vec<Vec<[f64; 4]>> {
        self.roc
            .as_deref()
            .map_or_else(Vec::new, |r| r.declared_t(l))
    }
}
