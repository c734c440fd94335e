//! The discrete part of one platoon run: per-wheel decisions, the
//! reconfiguration policy and the mission monitors, and what they record
//! ([`Detection`], [`Reconfiguration`], [`Monitor`]).
//!
//! Shared by the scalar simulator ([`super::PlatoonSim`]) and every lane of
//! the SIMD kernel (`engine::simd`), which both feed it residuals and poses
//! at each diagnosis sample: the decision logic exists once.

use crate::fdi::{CoherenceVector, Thresholds, WheelDecision, WheelSet};
pub use crate::mission::Geometry;
use crate::mission::{not_above, separation_of};
use crate::reconfig::{Action, Case, Policy, ReconfigurationPolicy, VehicleConfig};
use serde::Serialize;

/// First threshold crossing of one residual (vehicle and wheel 1-based in reports).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Detection {
    pub vehicle: usize,
    pub wheel: usize,
    /// "r1" or "r2".
    pub residual: &'static str,
    pub t: f64,
}

/// A reconfiguration applied to a vehicle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Reconfiguration {
    pub vehicle: usize,
    pub case: &'static str,
    /// Wheels freed by this action (1-based), empty for a removal.
    pub wheels_freed: Vec<usize>,
    pub removed: bool,
    pub t: f64,
}

/// Mission monitors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Monitor {
    /// First collision: `(t, vehicle a, vehicle b)`, 1-based.
    pub collision: Option<(f64, usize, usize)>,
    /// First lane departure of a platoon member: `(t, vehicle)`, 1-based.
    pub lane_departure: Option<(f64, usize)>,
    /// Smallest centre-to-centre X gap of a platoon member to the vehicle
    /// it follows (what its range sensor sees, `model::platoon::sees`:
    /// always positive) [m].
    pub min_gap: f64,
    /// Largest `|Y|` of a platoon member [m].
    pub max_abs_y: f64,
    /// Smallest [`Footprint::separation`] of two vehicles (removed ones
    /// included) at a diagnosis sample [m]: the collision margin, at most 0
    /// exactly when a collision was seen (after one, the deepest overlap,
    /// the model having no contact); infinite with fewer than two vehicles
    /// or before the first sample.
    pub min_separation: f64,
}

#[derive(Debug, Clone)]
pub struct Supervisor {
    n: usize,
    thresholds: Thresholds,
    policy: Policy,
    geometry: Geometry,
    /// `Footprint::reach` of two footprints of this geometry.
    reach: f64,
    config: Vec<VehicleConfig>,
    decisions: Vec<[WheelDecision; 4]>,
    crossed: Vec<[[bool; 2]; 4]>,
    /// When each wheel was declared faulty (NaN: never).
    declared_t: Vec<[f64; 4]>,
    pub detections: Vec<Detection>,
    pub declarations: Vec<Detection>,
    pub reconfigurations: Vec<Reconfiguration>,
    pub monitor: Monitor,
}

impl Supervisor {
    pub fn new(n: usize, thresholds: Thresholds, policy: Policy, geometry: Geometry) -> Self {
        Supervisor {
            n,
            thresholds,
            policy,
            geometry,
            reach: geometry.reach(),
            config: vec![VehicleConfig::default(); n],
            decisions: vec![[WheelDecision::default(); 4]; n],
            crossed: vec![[[false; 2]; 4]; n],
            declared_t: vec![[f64::NAN; 4]; n],
            detections: Vec::with_capacity(8 * n),
            declarations: Vec::with_capacity(4 * n),
            reconfigurations: Vec::with_capacity(n),
            monitor: Monitor {
                collision: None,
                lane_departure: None,
                min_gap: f64::INFINITY,
                max_abs_y: 0.0,
                min_separation: f64::INFINITY,
            },
        }
    }

    /// The thresholds this supervisor decides with.
    pub fn thresholds(&self) -> Thresholds {
        self.thresholds
    }

    pub fn config(&self, v: usize) -> VehicleConfig {
        self.config[v]
    }

    /// Runtime control: vehicle `v` takes `cfg` too (its freed wheels added,
    /// removed if `cfg` is), without a declaration or a reconfiguration
    /// record.
    pub fn impose_config(&mut self, v: usize, cfg: VehicleConfig) {
        let c = &mut self.config[v];
        c.freed = c.freed.union(cfg.freed);
        c.removed |= cfg.removed;
    }

    /// The current platoon leader (first member), if any.
    pub fn leader(&self) -> Option<usize> {
        (0..self.n).find(|&v| !self.config[v].removed)
    }

    /// When wheel `j` of vehicle `v` was declared faulty, if it was.
    pub fn declared_at(&self, v: usize, j: usize) -> Option<f64> {
        let t = self.declared_t[v][j];
        (!t.is_nan()).then_some(t)
    }

    /// Whether a wheel of vehicle `v` that is diagnosed (not freed, vehicle
    /// not removed) and not yet declared faulty has a debounce count running.
    /// When none has and every diagnosed wheel's residuals are within the
    /// thresholds, [`Self::diagnose_vehicle`] changes nothing and returns false.
    pub fn counting(&self, v: usize) -> bool {
        let cfg = self.config[v];
        !cfg.removed
            && self.decisions[v]
                .iter()
                .enumerate()
                .any(|(j, d)| !cfg.freed.contains(j) && !d.faulty && d.consecutive > 0)
    }

    /// Feeds vehicle `v`'s residuals `(r1, r2)` per wheel at the sample `t`;
    /// freed wheels and removed vehicles are masked. Returns true when the
    /// policy changed the vehicle's configuration.
    pub fn diagnose_vehicle(&mut self, v: usize, residuals: &[(f64, f64); 4], t: f64) -> bool {
        let th = self.thresholds;
        let cfg = self.config[v];
        let mut newly = false;
        for (j, &(r1, r2)) in residuals.iter().enumerate() {
            if cfg.removed || cfg.freed.contains(j) {
                continue;
            }
            let cv = CoherenceVector::evaluate(r1, r2, &th);
            for (b, name) in ["r1", "r2"].into_iter().enumerate() {
                if cv.0[b] && !self.crossed[v][j][b] {
                    self.crossed[v][j][b] = true;
                    self.detections.push(Detection {
                        vehicle: v + 1,
                        wheel: j + 1,
                        residual: name,
                        t,
                    });
                }
            }
            if self.decisions[v][j].update(cv, th.debounce) {
                newly = true;
                self.declared_t[v][j] = t;
                self.declarations.push(Detection {
                    vehicle: v + 1,
                    wheel: j + 1,
                    residual: if cv.0[0] { "r1" } else { "r2" },
                    t,
                });
            }
        }
        newly && self.reconfigure(v, t)
    }

    fn reconfigure(&mut self, v: usize, t: f64) -> bool {
        let mut faulty = WheelSet::EMPTY;
        for j in 0..4 {
            if self.decisions[v][j].faulty {
                faulty.insert(j);
            }
        }
        match self.policy.decide(faulty, self.config[v]) {
            Action::Nothing => false,
            Action::Free { wheels, case } => {
                let new = wheels.minus(self.config[v].freed);
                self.config[v].freed = self.config[v].freed.union(wheels);
                self.reconfigurations.push(Reconfiguration {
                    vehicle: v + 1,
                    case: case.label(),
                    wheels_freed: new.numbers(),
                    removed: false,
                    t,
                });
                true
            }
            Action::Remove { case } => {
                self.config[v].removed = true;
                self.reconfigurations.push(Reconfiguration {
                    vehicle: v + 1,
                    case: Case::label(case),
                    wheels_freed: Vec::new(),
                    removed: true,
                    t,
                });
                true
            }
        }
    }

    /// Updates the monitors at the sample `t` from each vehicle's pose
    /// `(X, Y, theta)` and the X gap it keeps to the vehicle it follows
    /// (`None` where its range sensor sees nobody: `model::platoon::sees`):
    /// [`Supervisor::watch_pair`] over every pair in `f64`, then
    /// [`Supervisor::watch_members`]. (The step loop computes the pairs in
    /// its lanes and calls the two itself.)
    pub fn watch_mission(
        &mut self,
        t: f64,
        pose: impl Fn(usize) -> (f64, f64, f64),
        gap: impl Fn(usize) -> Option<f64>,
    ) {
        let g = self.geometry;
        // every pose once (the pair loop below would ask for each twice or more)
        let mut poses = [(0.0, 0.0, 0.0); crate::model::MAX_VEHICLES];
        for (v, p) in poses[..self.n].iter_mut().enumerate() {
            *p = pose(v);
        }
        let mut headings = [(0.0, 1.0); crate::model::MAX_VEHICLES];
        for (v, h) in headings[..self.n].iter_mut().enumerate() {
            *h = poses[v].2.sin_cos();
        }
        let reach2 = self.reach * self.reach;
        for a in 0..self.n {
            for b in a + 1..self.n {
                let (dx, dy) = (poses[b].0 - poses[a].0, poses[b].1 - poses[a].1);
                let sep = separation_of(
                    dx,
                    dy,
                    headings[a],
                    headings[b],
                    0.5 * g.length,
                    0.5 * g.width,
                );
                self.watch_pair(t, a, b, sep, not_above(dx * dx + dy * dy, reach2));
            }
        }
        self.watch_members(t, |v| poses[v].1, gap);
    }

    /// The collision monitor over the pair `a < b` (0-based) at the sample
    /// `t`, from their footprints' separation (`mission::separation_of`)
    /// and whether their bounding circles touch (the centre distance within
    /// [`Supervisor::reach`]): the collision margin, and the first
    /// collision (in pair order) while none was seen, where both hold
    /// (`Footprint::overlaps_within`: near, and a separation not above 0).
    #[inline(always)]
    pub fn watch_pair(&mut self, t: f64, a: usize, b: usize, sep: f64, near: bool) {
        self.monitor.min_separation = self.monitor.min_separation.min(sep);
        if self.monitor.collision.is_none() && near && not_above(sep, 0.0) {
            self.monitor.collision = Some((t, a + 1, b + 1));
        }
    }

    /// The monitors of each platoon member (not removed) at the sample `t`
    /// from its lateral offset `y(v)` and the X gap it keeps to the vehicle
    /// it follows: the largest `|Y|`, the first lane departure, the
    /// smallest gap.
    pub fn watch_members(
        &mut self,
        t: f64,
        y: impl Fn(usize) -> f64,
        gap: impl Fn(usize) -> Option<f64>,
    ) {
        let g = self.geometry;
        for v in 0..self.n {
            if self.config[v].removed {
                continue;
            }
            let y = y(v);
            self.monitor.max_abs_y = self.monitor.max_abs_y.max(y.abs());
            if self.monitor.lane_departure.is_none() && g.departs_lane(y) {
                self.monitor.lane_departure = Some((t, v + 1));
            }
            // the gap it keeps to the vehicle it follows
            if let Some(s) = gap(v) {
                self.monitor.min_gap = self.monitor.min_gap.min(s);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Footprint;
    use crate::rng::RunRng;

    fn geometry() -> Geometry {
        Geometry {
            length: 4.0,
            width: 1.8,
            lane_width: 3.5,
        }
    }

    /// What the SIMD kernel relies on to skip a lane: with no debounce count
    /// running and every residual within its threshold, `diagnose_vehicle`
    /// changes nothing.
    #[test]
    fn quiet_samples_change_nothing() {
        let th = Thresholds {
            r1: 1.0,
            r2: 0.5,
            debounce: 3,
        };
        let mut sup = Supervisor::new(2, th, Policy::Paper, geometry());
        let mut rng = RunRng::new(7, 0, 0);
        let mut skipped = 0;
        for k in 0..4000 {
            let t = k as f64 * 0.01;
            for v in 0..2 {
                // mostly quiet, sometimes a burst above the thresholds
                let scale = if rng.uniform_f64() < 0.1 { 3.0 } else { 0.9 };
                let res: [(f64, f64); 4] = std::array::from_fn(|_| {
                    let a = (2.0 * rng.uniform_f64() - 1.0) * scale;
                    (a * th.r1, a * th.r2)
                });
                let within = res
                    .iter()
                    .all(|&(a, b)| a.abs() <= th.r1 && b.abs() <= th.r2);
                let quiet = within && !sup.counting(v);
                let before = format!("{sup:?}");
                let changed = sup.diagnose_vehicle(v, &res, t);
                if quiet {
                    assert!(!changed);
                    assert_eq!(format!("{sup:?}"), before, "sample {k}, vehicle {v}");
                    skipped += 1;
                }
            }
        }
        assert!(skipped > 500, "{skipped}");
        assert!(
            !sup.declarations.is_empty(),
            "the bursts must declare something"
        );
    }

    /// With the reach computed once, `watch_mission` finds the collisions
    /// `overlaps` finds.
    #[test]
    fn collision_prefilter_keeps_every_overlap() {
        let g = geometry();
        let mut rng = RunRng::new(11, 0, 0);
        for _ in 0..20000 {
            let pa = (0.0, 0.0, 0.3 * (rng.uniform_f64() - 0.5));
            let pb = (
                8.0 * (rng.uniform_f64() - 0.5),
                4.0 * (rng.uniform_f64() - 0.5),
                rng.uniform_f64() * 6.3,
            );
            let fp = |p: (f64, f64, f64)| Footprint {
                x: p.0,
                y: p.1,
                theta: p.2,
                half_length: 0.5 * g.length,
                half_width: 0.5 * g.width,
            };
            let mut sup = Supervisor::new(2, Thresholds::default(), Policy::Paper, g);
            sup.watch_mission(1.0, |v| if v == 0 { pa } else { pb }, |_| Some(1.0));
            assert_eq!(
                sup.monitor.collision.is_some(),
                fp(pa).overlaps(&fp(pb)),
                "{pa:?} {pb:?}"
            );
        }
    }
}
