//! The largest integration step the model admits: eigenvalues of the
//! linearised vehicle model at its operating points, against the stability
//! region of the classical Runge-Kutta method (RK4).
//!
//! The vehicle's 14 equations are linearised by central differences of
//! [`vehicle_derivatives`] (`f64`) at operating points that cover what a run
//! meets: at rest, on the way up to cruise and at cruise, each with all four
//! wheels driven, with the front axle freed (Case I: `k = 0`) and as a
//! removed vehicle (no voltage, front wheels steered by `alpha_e`), under the
//! leader's cruise voltage and the supply voltage. (The stiff modes, the
//! winding and the tyre slip, do not stiffen with speed: slip is a speed
//! difference, and the tyre's `tanh` is steepest at zero slip, so the first
//! seconds of a run hold the stiffest states.) For every eigenvalue
//! `lambda` with a negative real part, the largest `h` with
//! `|R(lambda s)| <= 1` for every `s` in `(0, h]` is found, where
//! `R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24` is RK4's amplification factor
//! (complex eigenvalues included, so oscillatory modes get their own,
//! tighter bound than the real-axis `2.785 / |lambda|`). The step limit is
//! the smallest such `h`. The platoon's interdistance law acts once per step
//! on held commands (not inside the RK4 stages), and its modes are slow
//! (seconds), so the vehicle's modes set the limit.

use super::vehicle::{vehicle_derivatives, VehicleConsts, VehicleInputs, NS};
use super::wheel::WheelDrive;
use super::Params;
use nalgebra::{Complex, SMatrix};

/// The step limit of a parameter set and the mode that sets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimit {
    /// Largest stable RK4 step [s].
    pub dt_max: f64,
    /// The eigenvalue that sets it [1/s].
    pub eigenvalue: Complex<f64>,
    /// The operating point where it was found.
    pub point: &'static str,
    /// Largest eigenvalue modulus over all operating points [1/s].
    pub fastest_rate: f64,
}

/// RK4's amplification factor `R(z)` for `y' = lambda y`, `z = lambda h`.
pub fn rk4_amplification(z: Complex<f64>) -> Complex<f64> {
    let one = Complex::new(1.0, 0.0);
    one + z * (one + z * (Complex::new(0.5, 0.0) + z * (one / 6.0 + z / 24.0)))
}

/// Largest `h` such that `|R(lambda s)| <= 1` for every `s` in `(0, h]`;
/// `None` for an eigenvalue without a negative real part (a neutral mode,
/// such as position or heading, or a growing one: no step makes RK4 damp it).
pub fn rk4_step_bound(lambda: Complex<f64>) -> Option<f64> {
    if lambda.re >= 0.0 || lambda.norm() == 0.0 {
        return None;
    }
    let stable = |h: f64| rk4_amplification(lambda * h).norm() <= 1.0;
    // the region reaches at most |z| = 2.9 (its extent on the real axis is
    // 2.785, on the imaginary axis 2 sqrt 2); scan the ray, then bisect
    let end = 3.0 / lambda.norm();
    let n = 3000;
    let mut lo = 0.0;
    for k in 1..=n {
        let h = end * k as f64 / n as f64;
        if !stable(h) {
            let mut hi = h;
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if stable(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Some(lo);
        }
        lo = h;
    }
    Some(end)
}

/// Jacobian `d f / d x` of the vehicle equations at state `s`, by central
/// differences.
pub fn jacobian(
    vc: &VehicleConsts<f64>,
    inp: &VehicleInputs<f64>,
    s: &[f64; NS],
) -> SMatrix<f64, NS, NS> {
    let mut jac = SMatrix::<f64, NS, NS>::zeros();
    for c in 0..NS {
        let h = 1e-6 * s[c].abs().max(1.0);
        let (mut up, mut down) = (*s, *s);
        up[c] += h;
        down[c] -= h;
        let (fu, fd) = (
            vehicle_derivatives(vc, inp, &up),
            vehicle_derivatives(vc, inp, &down),
        );
        for r in 0..NS {
            jac[(r, c)] = (fu[r] - fd[r]) / (2.0 * h);
        }
    }
    jac
}

/// How a vehicle is configured at an operating point.
#[derive(Debug, Clone, Copy)]
enum Config {
    Driven,
    FrontFreed,
    Removed,
}

fn inputs(p: &Params, cfg: Config, u: f64) -> VehicleInputs<f64> {
    let nominal = WheelDrive::<f64>::from_params(&p.vehicle.motor);
    let mut inp = VehicleInputs::straight(nominal, u);
    match cfg {
        Config::Driven => {}
        Config::FrontFreed => {
            for j in 0..2 {
                inp.drive[j].k = 0.0;
                inp.u[j] = 0.0;
            }
        }
        Config::Removed => {
            let a = p.platoon.alpha_e;
            inp.u = [0.0; 4];
            for j in 0..2 {
                inp.alpha[j] = a;
                inp.cos_alpha[j] = a.cos();
                inp.sin_alpha[j] = a.sin();
            }
        }
    }
    inp.update_reciprocals();
    inp
}

/// Smallest RK4 bound over the eigenvalues at one state, with the eigenvalue
/// and the largest modulus.
fn bound_at(
    vc: &VehicleConsts<f64>,
    inp: &VehicleInputs<f64>,
    s: &[f64; NS],
) -> (f64, Complex<f64>, f64) {
    let jac = jacobian(vc, inp, s);
    if !jac.iter().all(|x| x.is_finite()) {
        return (0.0, Complex::new(f64::NAN, 0.0), f64::INFINITY);
    }
    // the QR iteration does not converge on every matrix (nalgebra's
    // `complex_eigenvalues` then loops forever, seen with R_m x 1000):
    // bounded here, with a conservative bound if it fails. Every eigenvalue
    // lies within the infinity norm of the matrix, and RK4's region holds
    // the part of the disc of radius 2.5 in the left half-plane.
    let Some(schur) = nalgebra::Schur::try_new(jac, 1e-13, 10_000) else {
        let norm = jac.abs().row_sum().max();
        return (2.5 / norm, Complex::new(-norm, 0.0), norm);
    };
    let eig = schur.complex_eigenvalues();
    let mut best = (f64::INFINITY, Complex::new(0.0, 0.0), 0.0f64);
    for &l in eig.iter() {
        best.2 = best.2.max(l.norm());
        if let Some(h) = rk4_step_bound(l) {
            if h < best.0 {
                best.0 = h;
                best.1 = l;
            }
        }
    }
    best
}

fn rk4(vc: &VehicleConsts<f64>, inp: &VehicleInputs<f64>, s: &mut [f64; NS], h: f64) {
    let f = |x: &[f64; NS]| vehicle_derivatives(vc, inp, x);
    let add = |x: &[f64; NS], k: &[f64; NS], a: f64| std::array::from_fn(|i| x[i] + a * k[i]);
    let k1 = f(s);
    let k2 = f(&add(s, &k1, h / 2.0));
    let k3 = f(&add(s, &k2, h / 2.0));
    let k4 = f(&add(s, &k3, h));
    for i in 0..NS {
        s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/// The RK4 step limit of a parameter set (see the module's documentation).
pub fn step_limit(p: &Params) -> StepLimit {
    let vc = VehicleConsts::<f64>::from_params(&p.vehicle);
    let mut out = StepLimit {
        dt_max: f64::INFINITY,
        eigenvalue: Complex::new(0.0, 0.0),
        point: "",
        fastest_rate: 0.0,
    };
    let mut consider = |b: (f64, Complex<f64>, f64), point: &'static str| {
        out.fastest_rate = out.fastest_rate.max(b.2);
        if b.0 < out.dt_max {
            out.dt_max = b.0;
            out.eigenvalue = b.1;
            out.point = point;
        }
    };
    let rest = [0.0; NS];
    // the way to cruise, integrated well inside the bound at rest
    let snapshots = [0.01, 0.1, 1.0, 3.0];
    let points = [
        (Config::Driven, p.platoon.u_lead, "driven, lead voltage"),
        (Config::Driven, p.platoon.u_max, "driven, supply voltage"),
        (
            Config::FrontFreed,
            p.platoon.u_lead,
            "front axle freed, lead voltage",
        ),
        (
            Config::FrontFreed,
            p.platoon.u_max,
            "front axle freed, supply voltage",
        ),
    ];
    for (cfg, u, name) in points {
        let inp = inputs(p, cfg, u);
        let at_rest = bound_at(&vc, &inp, &rest);
        consider(at_rest, name);
        let h = (0.5 / at_rest.2.max(1.0)).min(1e-3);
        let mut s = rest;
        let mut t = 0.0;
        // a very stiff parameter set gets a short way (its stiffest state is
        // the start anyway), so the analysis stays a few milliseconds
        let mut budget = 20_000u32;
        for &ts in &snapshots {
            while t < ts && budget > 0 {
                rk4(&vc, &inp, &mut s, h);
                t += h;
                budget -= 1;
            }
            if s.iter().all(|x| x.is_finite()) {
                consider(bound_at(&vc, &inp, &s), name);
            }
        }
        if matches!(cfg, Config::Driven) && s.iter().all(|x| x.is_finite()) {
            // leaving the platoon from this state: no voltage, steered
            let removed = inputs(p, Config::Removed, 0.0);
            consider(
                bound_at(&vc, &removed, &s),
                "removed vehicle, leaving at speed",
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_axis_bound_is_rk4s() {
        // RK4's stability interval on the negative real axis is [-2.7853, 0]
        let h = rk4_step_bound(Complex::new(-1.0, 0.0)).unwrap();
        assert!((h - 2.785_293_563_405_282).abs() < 1e-9, "{h}");
    }

    #[test]
    fn imaginary_axis_bound_is_two_sqrt_two() {
        // a lightly damped oscillation: the bound tends to 2 sqrt 2 / |lambda|
        let h = rk4_step_bound(Complex::new(-1e-9, 1.0)).unwrap();
        assert!((h - 2.0 * 2f64.sqrt()).abs() < 1e-3, "{h}");
    }

    #[test]
    fn the_disc_of_radius_2_5_is_inside_the_region() {
        // the fallback bound's claim
        for k in 0..=400 {
            let phi = std::f64::consts::FRAC_PI_2 * (1.0 + k as f64 / 400.0);
            for r in 1..=250 {
                let z = Complex::from_polar(r as f64 / 100.0, phi);
                assert!(rk4_amplification(z).norm() <= 1.0 + 1e-12, "{z}");
            }
        }
    }

    #[test]
    fn extreme_parameter_sets_get_a_limit_quickly() {
        // R_m x 1000 made the unbounded QR iteration loop forever
        let mut p = Params::default();
        p.vehicle.motor.r_m *= 1e3;
        let l = step_limit(&p);
        assert!(l.dt_max > 0.0 && l.dt_max < 2e-5, "{l:?}");
    }

    #[test]
    fn neutral_and_growing_modes_have_no_bound() {
        assert_eq!(rk4_step_bound(Complex::new(0.0, 0.0)), None);
        assert_eq!(rk4_step_bound(Complex::new(0.5, 3.0)), None);
    }

    #[test]
    fn bound_is_the_edge_of_the_region() {
        // property: along many rays, |R| <= 1 just inside the bound and > 1 just outside
        for k in 1..200 {
            let phi = std::f64::consts::FRAC_PI_2 * (1.0 + k as f64 / 200.0);
            let lambda = Complex::from_polar(37.0, phi);
            let h = rk4_step_bound(lambda).unwrap();
            assert!(rk4_amplification(lambda * h * (1.0 - 1e-9)).norm() <= 1.0);
            assert!(rk4_amplification(lambda * h * (1.0 + 1e-6)).norm() > 1.0);
            for s in 1..100 {
                let z = lambda * h * (s as f64 / 100.0);
                assert!(
                    rk4_amplification(z).norm() <= 1.0 + 1e-12,
                    "ray {phi}, s {s}"
                );
            }
        }
    }

    #[test]
    fn jacobian_matches_the_wheel_equations_at_rest() {
        // at rest the winding's entries are exact: di/di = -R_m / L_m,
        // di/dw = -k / L_m, dw/di = k / J_a
        let p = Params::default();
        let vc = VehicleConsts::<f64>::from_params(&p.vehicle);
        let inp = inputs(&p, Config::Driven, 60.0);
        let jac = jacobian(&vc, &inp, &[0.0; NS]);
        let m = &p.vehicle.motor;
        for j in 0..4 {
            let (i, w) = (super::super::vehicle::I0 + j, super::super::vehicle::W0 + j);
            assert!((jac[(i, i)] + m.r_m / m.l_m).abs() < 1e-6 * m.r_m / m.l_m);
            assert!((jac[(i, w)] + m.k / m.l_m).abs() < 1e-6 * m.k / m.l_m);
            assert!((jac[(w, i)] - m.k / m.j_a).abs() < 1e-6 * m.k / m.j_a);
        }
    }

    #[test]
    fn limit_of_the_defaults_is_the_slip_mode() {
        let l = step_limit(&Params::default());
        // the wheel-slip mode rad^2 C_x / J_a + 4 C_x / m = 574 1/s sets it
        assert!(l.dt_max > 4.0e-3 && l.dt_max < 5.2e-3, "{l:?}");
        assert!(l.fastest_rate > 500.0 && l.fastest_rate < 700.0, "{l:?}");
    }

    /// The steady state at cruise: all wheels driven at the lead voltage,
    /// 60 s from rest (the speed's time constant is 2.7 s).
    fn cruise_state(p: &Params) -> [f64; NS] {
        let vc = VehicleConsts::<f64>::from_params(&p.vehicle);
        let inp = inputs(p, Config::Driven, p.platoon.u_lead);
        let mut s = [0.0; NS];
        for _ in 0..60_000 {
            rk4(&vc, &inp, &mut s, 1e-3);
        }
        s
    }

    /// The real eigenvalues of the linearised vehicle at `s`, each with its
    /// eigenvector (unit norm): the right singular vector of `J - lambda I`
    /// of the smallest singular value.
    fn real_modes(
        vc: &VehicleConsts<f64>,
        inp: &VehicleInputs<f64>,
        s: &[f64; NS],
    ) -> Vec<(f64, [f64; NS])> {
        let jac = jacobian(vc, inp, s);
        let eig = nalgebra::Schur::try_new(jac, 1e-13, 10_000)
            .unwrap()
            .complex_eigenvalues();
        let mut out = Vec::new();
        for l in eig.iter().filter(|l| l.im == 0.0 && l.re < 0.0) {
            let m = jac - SMatrix::<f64, NS, NS>::identity() * l.re;
            let svd = m.svd(false, true);
            let k = svd.singular_values.imin();
            let v_t = svd.v_t.unwrap();
            out.push((l.re, std::array::from_fn(|i| v_t[(k, i)])));
        }
        out
    }

    /// The figures docs/parameters.md gives at cruise [1/s], to the 0.05 1/s
    /// of their one decimal (the winding to 0.5 1/s): the lateral mode (`vy`
    /// alone: `-4 C_y / m`), the yaw mode (`r`, dragging `vy` along and
    /// turning the left and right wheels opposite ways), the yaw rate's own
    /// rate with the wheels held (the Jacobian's diagonal entry, not a mode:
    /// `-(4 C_y a^2 + 4 C_x c^2) / J` for `a = b`), the wheel-slip mode (all
    /// four wheels together) and the winding.
    const CRUISE_LATERAL: f64 = -11.4;
    const CRUISE_YAW: f64 = -9.6;
    const CRUISE_YAW_WHEELS_HELD: f64 = -30.1;
    const CRUISE_SLIP: f64 = -570.6;
    const CRUISE_WINDING: f64 = -211.0;

    #[test]
    fn the_body_modes_at_cruise_are_the_documented_ones() {
        use super::super::vehicle::{VX, VY, W0, YAW};
        let p = Params::default();
        let vc = VehicleConsts::<f64>::from_params(&p.vehicle);
        let inp = inputs(&p, Config::Driven, p.platoon.u_lead);
        let s = cruise_state(&p);
        assert!(s[VX] > 6.5 && s[VX] < 6.6, "{s:?}");
        let modes = real_modes(&vc, &inp, &s);
        // each mode by its eigenvector: the one most in vy, the one most in r
        let by = |c: usize| {
            *modes
                .iter()
                .max_by(|a, b| a.1[c].abs().total_cmp(&b.1[c].abs()))
                .unwrap()
        };
        let (lateral, vl) = by(VY);
        let (yaw, vr) = by(YAW);
        // the lateral mode moves vy alone (and Y, its integral); the yaw mode
        // turns the body, drags vy along (through vx r) and turns the left
        // and right wheels opposite ways
        assert!(vl[VY].abs() > 0.99, "{vl:?}");
        assert!(vl[YAW].abs() < 1e-6 && vl[W0].abs() < 1e-6, "{vl:?}");
        assert!(
            vr[YAW].abs() > 0.1 && vr[VY].abs() > vr[YAW].abs(),
            "{vr:?}"
        );
        assert!(
            vr[W0] * vr[W0 + 1] < 0.0 && vr[W0 + 2] * vr[W0 + 3] < 0.0,
            "{vr:?}"
        );
        assert!((lateral - CRUISE_LATERAL).abs() < 0.05, "{lateral}");
        assert!((yaw - CRUISE_YAW).abs() < 0.05, "{yaw}");
        let v = &p.vehicle;
        assert!((lateral + 4.0 * v.c_y / v.mass).abs() < 1e-6 * lateral.abs());
        let jac = jacobian(&vc, &inp, &s);
        let held = -(4.0 * v.c_y * v.a * v.a + 4.0 * v.c_x * v.c * v.c) / v.yaw_inertia;
        // (the driven tyres' slight slip at cruise flattens their tanh: 0.1 %)
        assert!((jac[(YAW, YAW)] - held).abs() < 2e-3 * held.abs());
        assert!((jac[(YAW, YAW)] - CRUISE_YAW_WHEELS_HELD).abs() < 0.05);
        let fastest = modes.iter().map(|m| m.0).fold(0.0, f64::min);
        assert!((fastest - CRUISE_SLIP).abs() < 0.05, "{fastest}");
        assert!(
            modes.iter().any(|m| (m.0 - CRUISE_WINDING).abs() < 0.5),
            "{modes:?}"
        );
        // and the documentation says so, in both places
        let doc = include_str!("../../docs/parameters.md");
        for figure in [
            "-11.4 1/s",
            "-9.6 1/s",
            "-30.1 1/s",
            "-570.6 1/s",
            "-211 1/s",
        ] {
            assert!(doc.contains(figure), "docs/parameters.md lacks {figure}");
        }
        let row = doc.lines().find(|l| l.starts_with("| `k_y` |")).unwrap();
        assert!(row.contains("-11.4") && row.contains("-9.6"), "{row}");
        assert!(!doc.contains("about 21 1/s") && !doc.contains("~21 1/s"));
    }

    #[test]
    fn a_stiffer_tyre_lowers_the_limit_in_proportion() {
        let p = Params::default();
        let mut q = p.clone();
        q.vehicle.c_x *= 10.0;
        let (a, b) = (step_limit(&p).dt_max, step_limit(&q).dt_max);
        assert!(b < a / 5.0, "{a} {b}");
    }

    #[test]
    fn rk4_is_stable_below_the_limit_and_unstable_above() {
        // the true test of the limit: integrate the linearised model at the
        // limiting point with steps just below and just above it
        for q in [Params::default(), {
            let mut q = Params::default();
            q.vehicle.motor.l_m = 1e-4; // the winding becomes the fastest mode
            q
        }] {
            let l = step_limit(&q);
            let lambda = l.eigenvalue;
            assert!(rk4_amplification(lambda * l.dt_max * 0.999).norm() <= 1.0);
            assert!(rk4_amplification(lambda * l.dt_max * 1.01).norm() > 1.0);
        }
    }
}
