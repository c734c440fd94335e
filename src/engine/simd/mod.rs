//! The CPU kernel, SIMD across platoons: [`kernel::Batch`] steps
//! [`SimdLevel::lanes`] runs together in struct-of-arrays form: the one step
//! loop (`sim::platoon_sim::Platoons`) over [`lanes::Lanes`], two AVX-512
//! registers of `f32` per model variable, or two AVX2 registers (measured
//! best in `BENCHMARKS.md`).
//!
//! One shipped binary (plain x86-64, no `target-cpu=native`) compiles the
//! kernel three times: for AVX-512, for AVX2 and for the baseline (SSE2), and
//! picks at run time the widest the CPU has ([`SimdLevel::detect`]). The
//! three compute bit-identical results: no reassociation, the same scalar
//! operations per lane, fused multiply-adds exactly where the model writes
//! `mul_add` (the FMA instruction on AVX2/AVX-512; on the x86-64 baseline,
//! which has no FMA instruction, the `f64` emulation of [`soft_fma`] across
//! the lanes, with `f32::mul_add` for the rare inputs it could round
//! differently: the same bits; tested). That emulation is a lane type of its
//! own, [`lanes::SoftLanes`], so the loop never names it.

pub mod kernel;
pub mod lanes;
pub mod soft_fma;

use super::{BatchConfig, Lane, LaneMetrics};
use crate::lane::LaneReal;
use lanes::{Lanes, SoftLanes};

/// Platoons per batch: one AVX-512 register of `f32`, two of AVX2.
pub const LANES: usize = 32;

/// The instruction set the kernel is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdLevel {
    /// AVX-512F (+VL, DQ, BW), 16 `f32` per register.
    Avx512,
    /// AVX2 and FMA, 8 `f32` per register.
    Avx2,
    /// x86-64 baseline SSE2, or any other architecture: what the compiler does.
    Baseline,
}

impl SimdLevel {
    /// The widest level this CPU runs.
    pub fn detect() -> SimdLevel {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
                && std::arch::is_x86_feature_detected!("avx512bw")
            {
                return SimdLevel::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return SimdLevel::Avx2;
            }
        }
        SimdLevel::Baseline
    }

    /// Whether this CPU can run `self`.
    pub fn available(self) -> bool {
        matches!(
            (self, SimdLevel::detect()),
            (SimdLevel::Baseline, _)
                | (SimdLevel::Avx2, SimdLevel::Avx2 | SimdLevel::Avx512)
                | (SimdLevel::Avx512, SimdLevel::Avx512)
        )
    }

    /// Platoons per batch at this level.
    pub fn lanes(self) -> usize {
        match self {
            SimdLevel::Avx512 => 32,
            SimdLevel::Avx2 | SimdLevel::Baseline => 16,
        }
    }

    /// What one vehicle-step of one lane reads and writes in the batch's
    /// arrays at this level [bytes] (see [`kernel::bytes_per_vehicle_step`]).
    pub fn bytes_per_vehicle_step(self) -> usize {
        match self {
            SimdLevel::Avx512 => kernel::bytes_per_vehicle_step::<Lanes<32>>(),
            SimdLevel::Avx2 | SimdLevel::Baseline => kernel::bytes_per_vehicle_step::<Lanes<16>>(),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            SimdLevel::Avx512 => "avx512",
            SimdLevel::Avx2 => "avx2",
            SimdLevel::Baseline => "baseline",
        }
    }

    pub fn from_name(s: &str) -> Option<SimdLevel> {
        [SimdLevel::Avx512, SimdLevel::Avx2, SimdLevel::Baseline]
            .into_iter()
            .find(|l| l.name() == s)
    }
}

/// Flush-to-zero and denormals-are-zero on this thread while alive (x86-64;
/// elsewhere nothing), restored on drop.
///
/// The current of a freed wheel decays exponentially (`exp(-R_m t / L_m)`)
/// and then lives in the `f32` subnormal range, which x86 handles in
/// microcode, for the whole vector: lanes reconfigured by the `paper` policy
/// ran 2.3x slower without this (`BENCHMARKS.md`). Values below 1.2e-38 carry
/// no physics, and GPUs flush them too. Both CPU kernels (SIMD and scalar)
/// run under it, so they stay bit-identical.
pub struct FlushDenormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushDenormals {
    #[allow(deprecated)] // _mm_getcsr/_mm_setcsr: the only stable access to MXCSR
    #[inline(never)] // a call: the operations after it see the new mode
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            // SAFETY: SSE is part of x86-64; only the FTZ (bit 15) and DAZ
            // (bit 6) modes change, no exception is unmasked.
            unsafe {
                let saved = _mm_getcsr();
                _mm_setcsr(saved | 0x8040);
                FlushDenormals { saved }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        FlushDenormals {}
    }
}

/// Whether subnormal `f32` results are flushed to zero on this thread now.
/// (Not inlined: LLVM does not order floating-point operations against a
/// change of MXCSR, a call does.)
#[inline(never)]
pub fn denormals_flushed() -> bool {
    let tiny = std::hint::black_box(f32::MIN_POSITIVE);
    tiny * std::hint::black_box(0.5f32) == 0.0
}

impl Default for FlushDenormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushDenormals {
    #[allow(deprecated)]
    #[inline(never)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the mode word read in `new`.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.saved)
        }
    }
}

/// Runs up to `level.lanes()` lanes as one batch at `level`; results in lane
/// order (`Batch::run` sets [`FlushDenormals`]).
///
/// # Panics
/// If `level` is not [`SimdLevel::available`] here, or `lanes` is empty or
/// longer than `level.lanes()`.
pub fn run_batch(cfg: &BatchConfig, lanes: &[Lane], level: SimdLevel) -> Vec<LaneMetrics> {
    assert!(
        level.available(),
        "{} is not available on this CPU",
        level.name()
    );
    match level {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the features were detected at run time (`available`).
        SimdLevel::Avx512 => unsafe { run_avx512(cfg, lanes) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { run_avx2(cfg, lanes) },
        _ if BASELINE_EMULATES_FMA => run_generic::<SoftLanes<16>>(cfg, lanes),
        _ => run_generic::<Lanes<16>>(cfg, lanes),
    }
}

/// Whether the baseline build runs on [`SoftLanes`], whose `mul_add` is the
/// `f64` emulation of [`soft_fma`] (x86-64 without FMA in the build: SSE2,
/// where `f32::mul_add` is a library call per lane), rather than on
/// [`Lanes`] (other architectures, whose baseline has an FMA instruction).
pub const BASELINE_EMULATES_FMA: bool =
    cfg!(all(target_arch = "x86_64", not(target_feature = "fma")));

#[inline(always)]
fn run_generic<L: LaneReal>(cfg: &BatchConfig, lanes: &[Lane]) -> Vec<LaneMetrics> {
    kernel::Batch::<L>::new(cfg, lanes).run()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn run_avx512(cfg: &BatchConfig, lanes: &[Lane]) -> Vec<LaneMetrics> {
    run_generic::<Lanes<32>>(cfg, lanes)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn run_avx2(cfg: &BatchConfig, lanes: &[Lane]) -> Vec<LaneMetrics> {
    run_generic::<Lanes<16>>(cfg, lanes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_guard_flushes_subnormals_and_restores_the_mode() {
        let before = denormals_flushed();
        {
            let _g = FlushDenormals::new();
            #[cfg(target_arch = "x86_64")]
            assert!(denormals_flushed());
        }
        assert_eq!(denormals_flushed(), before);
    }

    /// The ROC shadows' skips along 16 and 32 SIMD lanes (lanes that need
    /// the sample next to lanes that do not) against the plain loop.
    #[test]
    fn roc_skips_along_the_lanes_are_the_plain_loop() {
        crate::sim::roc_shadows::check_skips_against_plain_loop::<Lanes<16>>();
        crate::sim::roc_shadows::check_skips_against_plain_loop::<SoftLanes<32>>();
    }
}
