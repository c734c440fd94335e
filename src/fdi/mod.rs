//! `S_c`: fault detection by analytical redundancy relations (docs/model.md,
//! "Residuals"). Two residuals per wheel ([`residuals`]), thresholds, coherence
//! vectors and the wheel-level decision with debounce ([`coherence`]).

pub mod coherence;
pub mod residuals;

pub use coherence::{CoherenceVector, Thresholds, WheelDecision};
pub use residuals::{ArrWindow, Measurement};

/// The command change [V] from one step to the next above which a
/// vehicle's diagnosis window is not judged. The ARR integrals are
/// trapezoidal sums over sampled measurements; across a jump of the
/// voltage the diagnoser itself commanded (the start from rest, a step of
/// the lead profile, a follower that starts or stops seeing a vehicle, a
/// feed-forward that changes with a reconfiguration ahead) the current's
/// fast rise makes their error read as a residual. So, as a real
/// diagnoser blanks its own transients, the window in which the command
/// jumps is evaluated but neither compared with the thresholds nor counted
/// for the debounce (the counts hold). A smooth command changes by well
/// under 0.1 V per step at any accepted step; a 1 V jump leaves under 2 %
/// of a threshold in the next window at `dt = 2 ms`
/// (`sim::step_check`'s twin checks what remains).
pub const JUMP_MASK_V: f64 = 1.0;

/// A set of wheels of one vehicle, bit `j` for wheel `j` (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct WheelSet(pub u8);

impl WheelSet {
    pub const EMPTY: WheelSet = WheelSet(0);
    pub fn single(j: usize) -> Self {
        WheelSet(1 << j)
    }
    pub fn contains(self, j: usize) -> bool {
        self.0 & (1 << j) != 0
    }
    pub fn insert(&mut self, j: usize) {
        self.0 |= 1 << j;
    }
    pub fn union(self, o: WheelSet) -> WheelSet {
        WheelSet(self.0 | o.0)
    }
    pub fn minus(self, o: WheelSet) -> WheelSet {
        WheelSet(self.0 & !o.0)
    }
    pub fn len(self) -> u32 {
        self.0.count_ones()
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    pub fn is_subset(self, o: WheelSet) -> bool {
        self.0 & !o.0 == 0
    }
    /// 1-based wheel numbers, as in the paper.
    pub fn numbers(self) -> Vec<usize> {
        (0..4)
            .filter(|&j| self.contains(j))
            .map(|j| j + 1)
            .collect()
    }
}
