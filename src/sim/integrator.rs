//! Fixed-step explicit Runge-Kutta 4.
//!
//! The step is bounded by the model's fastest mode (the wheel-slip mode,
//! `rad^2 C_x / J_a`, and the winding `R_m / L_m`): RK4 is stable for
//! `|lambda dt| <= 2.78`; the default `dt = 1 ms` keeps `|lambda dt| ~ 0.6`,
//! where RK4's amplitude error is below 1e-3 per step on the stiffest mode
//! and far smaller on the slow body modes. See `docs/parameters.md`.

use crate::model::vehicle::{SplitState, NS};
use crate::real::Arith;

/// RK4 on a [`SplitState`]: stages are evaluated at `hi + (lo + h k)` and the
/// step's increment is added to `lo` only, then whole quanta are folded.
#[inline(always)]
pub fn rk4_step_split<R: Arith>(s: &mut SplitState<R>, dt: R, f: impl Fn(&[R; NS]) -> [R; NS]) {
    let half = dt * R::c(0.5);
    let k1 = f(&s.value());
    let k2 = f(&stage(s, half, &k1));
    let k3 = f(&stage(s, half, &k2));
    let k4 = f(&stage(s, dt, &k3));
    let sixth = dt / R::c(6.0);
    let two = R::c(2.0);
    crate::each_state!(n => {
        s.lo[n] = sixth.mul_add(two.mul_add(k2[n] + k3[n], k1[n]) + k4[n], s.lo[n])
    });
    s.fold();
}

/// The stage point `hi + (lo + h k)`. A function, not a closure: a closure
/// is compiled on its own, without the instruction set of the SIMD kernel
/// it is inlined into, and its `mul_add` would become a libm call.
#[inline(always)]
fn stage<R: Arith>(s: &SplitState<R>, h: R, k: &[R; NS]) -> [R; NS] {
    let mut out = s.hi;
    crate::each_state!(n => out[n] += h.mul_add(k[n], s.lo[n]));
    out
}

/// One RK4 step of `ds/dt = f(s)` with step `dt`; `f` must not allocate.
#[inline(always)]
pub fn rk4_step<R: Arith, const N: usize>(
    s: &[R; N],
    dt: R,
    f: impl Fn(&[R; N]) -> [R; N],
) -> [R; N] {
    let half = dt * R::c(0.5);
    let k1 = f(s);
    let k2 = f(&axpy(s, half, &k1));
    let k3 = f(&axpy(s, half, &k2));
    let k4 = f(&axpy(s, dt, &k3));
    let sixth = dt / R::c(6.0);
    let mut out = *s;
    for n in 0..N {
        out[n] += sixth * (k1[n] + R::c(2.0) * (k2[n] + k3[n]) + k4[n]);
    }
    out
}

#[inline(always)]
fn axpy<R: Arith, const N: usize>(s: &[R; N], h: R, k: &[R; N]) -> [R; N] {
    let mut out = *s;
    for n in 0..N {
        out[n] += h * k[n];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourth_order_on_exponential() {
        // ds/dt = -s, s(0) = 1: the error at t = 1 must fall 16x when dt halves
        let err = |n: usize| {
            let dt = 1.0 / n as f64;
            let mut s = [1.0f64];
            for _ in 0..n {
                s = rk4_step(&s, dt, |x| [-x[0]]);
            }
            (s[0] - (-1.0f64).exp()).abs()
        };
        let ratio = err(10) / err(20);
        assert!((ratio - 16.0).abs() < 1.5, "ratio {ratio}");
    }
}
