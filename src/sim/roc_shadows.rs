//! The threshold ROC's shadow diagnosers: a [`StepObserver`] of the
//! diagnosis, off the step loop unless a run asks for it
//! (`PlatoonSim::track_roc`, a campaign's `[fdi] roc`).

use super::observer::{Diagnosis, StepObserver};
use crate::fdi::Thresholds;
use crate::lane::{any, lanes, LaneReal, Mask};
use crate::real::{at_most, Arith};
use crate::Invalid;

/// Most threshold levels [`RocShadows::new`] takes: a campaign's 32
/// `[fdi] roc` levels and the scale 1 it may insert (defined here, in the
/// simulator, so that it does not depend on the campaign).
pub const MAX_ROC_LEVELS: usize = 33;

/// Shadow diagnosers at threshold scales `s_0 < s_1 < ...`: per level,
/// vehicle and diagnosed wheel the acting comparison with both thresholds
/// scaled (`|r1| > t1 s || |r2| > t2 s`, NaN incoherent), a debounce count
/// with the acting debounce and the first declaration time. They never act:
/// they see the residuals and the wheels the acting diagnoser diagnoses
/// ([`StepObserver::diagnosis`], before its decision).
///
/// The thresholds grow with the level, so a sample incoherent at a level is
/// incoherent at every lower one, each level's count is at most the count
/// of the level below, and the declared levels of a wheel are a prefix:
/// the state is that prefix's length and the counts above it, and a sample
/// coherent at the first undeclared level with its count at zero (the
/// common case) costs one comparison. (The plain loop, every level's count
/// every sample, declares the same levels at the same times: the test
/// `skips_are_the_plain_loop`.)
#[derive(Clone)]
pub struct RocShadows<L: LaneReal> {
    levels: usize,
    vehicles: usize,
    /// `t1 s`, `t2 s` per level, rounded down to the lane precision
    /// ([`at_most`]), as the acting diagnoser's thresholds.
    th1: Vec<L>,
    th2: Vec<L>,
    /// Debounce per lane (at least 1).
    debounce: Vec<u32>,
    /// Declared levels per lane, vehicle and wheel (`(l n + v) 4 + j`).
    upto: Vec<u8>,
    /// Debounce counts per wheel and level (`wheel * levels + level`).
    count: Vec<u32>,
    /// First declaration time per wheel and level (NaN: never).
    declared: Vec<f64>,
    /// Per vehicle and wheel, along the lanes: the thresholds of the first
    /// undeclared level (`inf` once every level is declared) and whether its
    /// count runs. A lane coherent there with no count running changes
    /// nothing, so a wheel where every lane is so is skipped at the cost of
    /// a few vector operations.
    next_th: Vec<[(L, L); 4]>,
    next_counting: Vec<[Mask<L>; 4]>,
}

/// `a <= t`: false where either is NaN, so `!within(|r|, t)` is the
/// acting diagnoser's "incoherent" (a NaN residual is).
#[inline(always)]
fn within<T: PartialOrd>(a: T, t: T) -> bool {
    a <= t
}

/// `(|r1|, |r2|)` of lane `l`.
#[inline(always)]
fn abs_lane<L: LaneReal>(r: &(L, L), l: usize) -> (L::Elem, L::Elem) {
    (
        num_traits::Float::abs(r.0.lane(l)),
        num_traits::Float::abs(r.1.lane(l)),
    )
}

impl<L: LaneReal> RocShadows<L> {
    /// Shadow diagnosers at threshold `scales` (each lane's `r1` and `r2`
    /// thresholds, `lanes[l]`, times the scale) on `vehicles` vehicles, with
    /// each lane's debounce: at most [`MAX_ROC_LEVELS`] scales, ascending,
    /// finite, positive.
    pub fn new(lanes_th: &[Thresholds], vehicles: usize, scales: &[f64]) -> Result<Self, Invalid> {
        assert_eq!(lanes_th.len(), L::WIDTH, "one thresholds per lane");
        if scales.is_empty() || scales.len() > MAX_ROC_LEVELS {
            return Err(Invalid::new(
                "roc_scales",
                format!("1 to {MAX_ROC_LEVELS} ROC levels, got {}", scales.len()),
            ));
        }
        if scales.iter().any(|s| !(s.is_finite() && *s > 0.0))
            || scales.windows(2).any(|w| w[0] >= w[1])
        {
            return Err(Invalid::new(
                "roc_scales",
                "ROC scales must be positive, finite and ascending",
            ));
        }
        let per_level =
            |s: f64, r: fn(&Thresholds) -> f64| lanes::<L>(|l| at_most(r(&lanes_th[l]) * s));
        let wheels = L::WIDTH * vehicles * 4;
        let levels = scales.len();
        let th1: Vec<L> = scales.iter().map(|&s| per_level(s, |t| t.r1)).collect();
        let th2: Vec<L> = scales.iter().map(|&s| per_level(s, |t| t.r2)).collect();
        Ok(RocShadows {
            levels,
            vehicles,
            next_th: vec![[(th1[0], th2[0]); 4]; vehicles],
            next_counting: vec![[L::per_lane(|_| false); 4]; vehicles],
            th1,
            th2,
            debounce: lanes_th.iter().map(|t| t.debounce.max(1)).collect(),
            upto: vec![0; wheels],
            count: vec![0; wheels * levels],
            declared: vec![f64::NAN; wheels * levels],
        })
    }

    /// Lane `l`'s declaration times, `[level][vehicle][wheel]` (NaN: never).
    pub fn declared_t(&self, l: usize) -> Vec<Vec<[f64; 4]>> {
        let (n, levels) = (self.vehicles, self.levels);
        (0..levels)
            .map(|i| {
                (0..n)
                    .map(|v| {
                        std::array::from_fn(|j| self.declared[((l * n + v) * 4 + j) * levels + i])
                    })
                    .collect()
            })
            .collect()
    }

    /// Lane `l`'s wheel `j` of vehicle `v` takes a sample with `(|r1|,
    /// |r2|) = a` at `t`: the counts of the undeclared levels, the levels
    /// it declares, and the next level's thresholds and count.
    #[inline(always)]
    fn wheel_sample(&mut self, l: usize, v: usize, j: usize, a: (L::Elem, L::Elem), t: f64) {
        let levels = self.levels;
        let d = self.debounce[l];
        let w = (l * self.vehicles + v) * 4 + j;
        let mut upto = self.upto[w] as usize;
        if upto == levels {
            return;
        }
        let (th1, th2) = (&self.th1, &self.th2);
        // true for NaN, as it must be
        let incoherent = |i: usize| !within(a.0, th1[i].lane(l)) | !within(a.1, th2[i].lane(l));
        let count = &mut self.count[w * levels..(w + 1) * levels];
        // the levels incoherent now: `upto..k`
        let mut k = upto;
        while k < levels && incoherent(k) {
            k += 1;
        }
        for c in &mut count[upto..k] {
            *c += 1;
        }
        for c in &mut count[k..] {
            if *c == 0 {
                break;
            }
            *c = 0;
        }
        while upto < levels && count[upto] >= d {
            self.declared[w * levels + upto] = t;
            upto += 1;
        }
        let running = upto < levels && count[upto] > 0;
        self.upto[w] = upto as u8;
        self.next_counting[v][j][l] = running;
        let (t1, t2) = if upto < levels {
            (self.th1[upto].lane(l), self.th2[upto].lane(l))
        } else {
            let inf = L::Elem::c(f64::INFINITY);
            (inf, inf)
        };
        self.next_th[v][j].0.set_lane(l, t1);
        self.next_th[v][j].1.set_lane(l, t2);
    }
}

impl<L: LaneReal> StepObserver<L> for RocShadows<L> {
    /// Feeds vehicle `d.v`'s residuals of this sample to the shadows of the
    /// wheels the acting diagnoser diagnoses.
    #[inline(never)]
    fn diagnosis(&mut self, d: &Diagnosis<L>) {
        let v = d.v;
        for j in 0..4 {
            let r = &d.residuals[j];
            let (n1, n2) = self.next_th[v][j];
            let counting = &self.next_counting[v][j];
            // the diagnosed lanes where this sample may change something
            // (a NaN residual: true)
            let need: Mask<L> = L::per_lane(|l| {
                let a = abs_lane(r, l);
                d.diagnosed(l, j)
                    & (counting[l] | !within(a.0, n1.lane(l)) | !within(a.1, n2.lane(l)))
            });
            if !any::<L>(&need) {
                continue;
            }
            for l in 0..L::WIDTH {
                if need[l] {
                    self.wheel_sample(l, v, j, abs_lane(r, l), d.t);
                }
            }
        }
    }
}

/// The shadows without a skip, for the tests: every level's count of every
/// diagnosed wheel, every sample, and its first time at the debounce.
#[cfg(test)]
pub(crate) mod plain {
    use super::*;

    pub struct PlainShadows<L: LaneReal> {
        pub th1: Vec<L>,
        pub th2: Vec<L>,
        pub debounce: Vec<u32>,
        pub vehicles: usize,
        /// `[(l n + v) 4 + j][level]`.
        pub count: Vec<Vec<u32>>,
        pub declared: Vec<Vec<f64>>,
    }

    impl<L: LaneReal> PlainShadows<L> {
        pub fn new(lanes_th: &[Thresholds], vehicles: usize, scales: &[f64]) -> Self {
            let per_level =
                |s: f64, r: fn(&Thresholds) -> f64| lanes::<L>(|l| at_most(r(&lanes_th[l]) * s));
            let wheels = L::WIDTH * vehicles * 4;
            PlainShadows {
                th1: scales.iter().map(|&s| per_level(s, |t| t.r1)).collect(),
                th2: scales.iter().map(|&s| per_level(s, |t| t.r2)).collect(),
                debounce: lanes_th.iter().map(|t| t.debounce.max(1)).collect(),
                vehicles,
                count: vec![vec![0; scales.len()]; wheels],
                declared: vec![vec![f64::NAN; scales.len()]; wheels],
            }
        }

        /// `[level][vehicle][wheel]` of lane `l`, as `RocShadows::declared_t`.
        pub fn declared_t(&self, l: usize) -> Vec<Vec<[f64; 4]>> {
            let n = self.vehicles;
            (0..self.th1.len())
                .map(|i| {
                    (0..n)
                        .map(|v| std::array::from_fn(|j| self.declared[(l * n + v) * 4 + j][i]))
                        .collect()
                })
                .collect()
        }
    }

    impl<L: LaneReal> StepObserver<L> for PlainShadows<L> {
        fn diagnosis(&mut self, d: &Diagnosis<L>) {
            for l in 0..L::WIDTH {
                for j in 0..4 {
                    if !d.diagnosed(l, j) {
                        continue;
                    }
                    let a = abs_lane(&d.residuals[j], l);
                    let w = (l * self.vehicles + d.v) * 4 + j;
                    for i in 0..self.th1.len() {
                        let incoherent =
                            !(a.0 <= self.th1[i].lane(l) && a.1 <= self.th2[i].lane(l));
                        let c = &mut self.count[w][i];
                        *c = if incoherent { *c + 1 } else { 0 };
                        if *c >= self.debounce[l] && self.declared[w][i].is_nan() {
                            self.declared[w][i] = d.t;
                        }
                    }
                }
            }
        }
    }
}

/// The skip-free loop against the shadows over random residual sequences,
/// along the lanes of `L` (called for the scalar floats here and for the
/// SIMD lanes in `engine::simd`).
#[cfg(test)]
pub(crate) fn check_skips_against_plain_loop<L: LaneReal>() {
    use plain::PlainShadows;
    // xorshift64*: the test's own draws, uniform in [0, 1)
    struct Draws(u64);
    impl Draws {
        fn unit(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
    }
    /// A residual around the threshold `th` in `phase` (quiet, faulty,
    /// noisy), now and then NaN or zero, either sign.
    fn draw(th: f64, phase: usize, even: bool, u: &mut Draws) -> f64 {
        let x = u.unit();
        let mag = match phase {
            0 => th * 0.8 * u.unit(),
            1 if even => th * 0.1 * 80f64.powf(u.unit()),
            _ => th * 0.05 * 200f64.powf(u.unit()),
        };
        let m = if x < 0.01 {
            f64::NAN
        } else if x < 0.03 {
            0.0
        } else {
            mag
        };
        if u.unit() < 0.5 {
            -m
        } else {
            m
        }
    }
    let mut checked = 0usize;
    for seed in 0..24u64 {
        let mut u = Draws(0x9e37_79b9_7f4a_7c15 ^ (seed + 1).wrapping_mul(0xd1b5_4a32_d192_ed03));
        for debounce in [1u32, 3] {
            for levels in [2usize, 17, 33] {
                let vehicles = 1 + (seed % 3) as usize;
                // per lane: thresholds, and the debounce (a lane's own in
                // one case in four)
                let lanes_th: Vec<Thresholds> = (0..L::WIDTH)
                    .map(|_| Thresholds {
                        r1: 0.05 + u.unit(),
                        r2: 0.5 + 4.0 * u.unit(),
                        debounce: if seed % 4 == 3 {
                            1 + (u.unit() * 4.0) as u32
                        } else {
                            debounce
                        },
                    })
                    .collect();
                // ascending scales around 1 (one an exact 1 where levels > 2)
                let mut scales: Vec<f64> =
                    (0..levels).map(|_| 0.1 * 60f64.powf(u.unit())).collect();
                if levels > 2 {
                    scales[0] = 1.0;
                }
                scales.sort_by(f64::total_cmp);
                scales.dedup();
                let mut fast = RocShadows::<L>::new(&lanes_th, vehicles, &scales).unwrap();
                let mut slow = PlainShadows::<L>::new(&lanes_th, vehicles, &scales);
                let f = |x: f64| <L::Elem as Arith>::c(x);
                let mut diverged: Mask<L> = L::per_lane(|_| false);
                let mut freed = vec![[L::per_lane(|_| false); 4]; vehicles];
                let mut removed = vec![L::per_lane(|_| false); vehicles];
                // a sequence in phases: quiet, faulty wheels, noisy
                let samples = 200;
                for k in 0..samples {
                    let t = 0.01 * (k + 1) as f64;
                    let phase = (k / 40) % 3;
                    for v in 0..vehicles {
                        let masked: Mask<L> = L::per_lane(|_| u.unit() < 0.05);
                        let residuals: [(L, L); 4] = std::array::from_fn(|j| {
                            let even = j % 2 == 0;
                            let r1 = lanes::<L>(|l| f(draw(lanes_th[l].r1, phase, even, &mut u)));
                            let r2 = lanes::<L>(|l| f(draw(lanes_th[l].r2, phase, even, &mut u)));
                            (r1, r2)
                        });
                        let d = Diagnosis {
                            v,
                            t,
                            residuals: &residuals,
                            freed: &freed[v],
                            removed: &removed[v],
                            masked: &masked,
                            diverged: &diverged,
                        };
                        fast.diagnosis(&d);
                        slow.diagnosis(&d);
                        // now and then a wheel freed, a vehicle removed, a
                        // lane diverged: no longer diagnosed
                        for l in 0..L::WIDTH {
                            if u.unit() < 0.004 {
                                freed[v][(u.unit() * 4.0) as usize % 4][l] = true;
                            }
                            if u.unit() < 0.002 {
                                removed[v][l] = true;
                            }
                            if u.unit() < 0.001 {
                                diverged[l] = true;
                            }
                        }
                    }
                }
                for l in 0..L::WIDTH {
                    let bits = |d: Vec<Vec<[f64; 4]>>| -> Vec<u64> {
                        d.iter().flatten().flatten().map(|t| t.to_bits()).collect()
                    };
                    let (a, b) = (bits(fast.declared_t(l)), bits(slow.declared_t(l)));
                    assert_eq!(
                        a, b,
                        "seed {seed}, debounce {debounce}, {levels} levels, lane {l}"
                    );
                    checked += a.iter().filter(|t| !f64::from_bits(**t).is_nan()).count();
                }
            }
        }
    }
    // the sequences declare something (the comparison is not of NaNs only)
    assert!(checked > 1000, "{checked} declarations");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skips_are_the_plain_loop() {
        check_skips_against_plain_loop::<f32>();
        check_skips_against_plain_loop::<f64>();
    }

    /// The same on runs: the scenarios' residuals with sensor noise, the
    /// reconfigurations of their policy (freed wheels, removed vehicles)
    /// and the command-jump masks, the shadows and the plain loop observing
    /// one step loop.
    #[test]
    fn skips_are_the_plain_loop_on_runs() {
        use super::plain::PlainShadows;
        use crate::sim::platoon_sim::{Platoons, SensorNoise};
        use crate::sim::scenario::{ScenarioName, ScenarioSpec};
        let mut declared = 0;
        for (name, debounce, levels) in [
            (ScenarioName::Faulty, 1, 17),
            (ScenarioName::Reconfigured, 3, 33),
            (ScenarioName::Normal, 1, 2),
            (ScenarioName::Faulty, 3, 2),
        ] {
            for seed in 0..2 {
                let mut run = ScenarioSpec::seed(name).run;
                run.duration = 4.0;
                run.thresholds.debounce = debounce;
                run.noise = Some(SensorNoise {
                    current_std: 0.05,
                    speed_std: 0.02,
                    seed,
                    run: 3,
                });
                let scales: Vec<f64> = (0..levels)
                    .map(|i| 0.25 * 16f64.powf(i as f64 / (levels - 1) as f64))
                    .collect();
                let mut p = Platoons::<f32>::new(&run, &[run.lane_inputs()]);
                let th = p.lane_thresholds();
                let mut fast = RocShadows::<f32>::new(&th, p.vehicles(), &scales).unwrap();
                let mut slow = PlainShadows::<f32>::new(&th, p.vehicles(), &scales);
                for _ in 0..p.total_steps() {
                    if p.step(&mut (&mut fast, &mut slow)) {
                        break;
                    }
                }
                let bits = |d: Vec<Vec<[f64; 4]>>| -> Vec<u64> {
                    d.iter().flatten().flatten().map(|t| t.to_bits()).collect()
                };
                let (a, b) = (bits(fast.declared_t(0)), bits(slow.declared_t(0)));
                assert_eq!(
                    a, b,
                    "{name:?}, seed {seed}, debounce {debounce}, {levels} levels"
                );
                declared += a.iter().filter(|t| !f64::from_bits(**t).is_nan()).count();
            }
        }
        assert!(declared > 20, "{declared} declarations");
    }

    #[test]
    fn bad_scales_are_refused() {
        let th = [Thresholds::default()];
        let new = |s: &[f64]| {
            RocShadows::<f32>::new(&th, 2, s)
                .map(|_| ())
                .map_err(|e| e.message)
        };
        assert_eq!(new(&[0.5, 1.0]), Ok(()));
        assert_eq!(new(&[]), Err("1 to 33 ROC levels, got 0".into()));
        let many: Vec<f64> = (1..=34).map(f64::from).collect();
        assert_eq!(new(&many), Err("1 to 33 ROC levels, got 34".into()));
        for bad in [
            [1.0, 1.0],
            [2.0, 1.0],
            [0.0, 1.0],
            [f64::NAN, 1.0],
            [1.0, f64::INFINITY],
        ] {
            assert_eq!(
                new(&bad),
                Err("ROC scales must be positive, finite and ascending".into()),
                "{bad:?}"
            );
        }
    }
}
