//! L3: macroscopic traffic variables over the vehicles in the platoon
//! (the paper's equations (1)-(4); there are `n - 1` headways for `n` vehicles).

/// Traffic variables; `None` fields when fewer than two vehicles remain.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Traffic {
    /// Mean headway `s_bar` [m].
    pub mean_headway: Option<f64>,
    /// Density `rho = 1 / s_bar` [veh/m].
    pub density: Option<f64>,
    /// Space-mean speed `v_bar` [m/s].
    pub mean_speed: Option<f64>,
    /// Flow `q = rho v_bar` [veh/s].
    pub flow: Option<f64>,
}

impl Traffic {
    /// From the `X` and `Xdot` of the platoon members on the road, in any
    /// order: the `n - 1` headways are those between neighbours along the
    /// road (the members sorted by `X`), so their mean is the platoon's
    /// length over `n - 1` and never negative; with every member at one `X`
    /// the density is undefined.
    pub fn from_members(x: impl Iterator<Item = (f64, f64)>) -> Traffic {
        let (mut n, mut sum_v) = (0usize, 0.0);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (xk, vk) in x {
            lo = lo.min(xk);
            hi = hi.max(xk);
            sum_v += vk;
            n += 1;
        }
        if n == 0 {
            return Traffic::default();
        }
        let mean_speed = Some(sum_v / n as f64);
        let s_bar = (hi - lo) / (n - 1).max(1) as f64;
        // (a NaN position leaves the density undefined too)
        if n < 2 || s_bar.is_nan() || s_bar <= 0.0 {
            return Traffic {
                mean_speed,
                ..Traffic::default()
            };
        }
        let rho = 1.0 / s_bar;
        Traffic {
            mean_headway: Some(s_bar),
            density: Some(rho),
            mean_speed,
            flow: mean_speed.map(|v| rho * v),
        }
    }

    /// Density in veh/km.
    pub fn density_per_km(&self) -> Option<f64> {
        self.density.map(|r| r * 1000.0)
    }

    /// Flow in veh/h.
    pub fn flow_per_hour(&self) -> Option<f64> {
        self.flow.map(|q| q * 3600.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_vehicles_two_headways() {
        let t = Traffic::from_members([(20.0, 5.0), (15.0, 6.0), (8.0, 7.0)].into_iter());
        assert_eq!(t.mean_headway, Some(6.0));
        assert!((t.density_per_km().unwrap() - 1000.0 / 6.0).abs() < 1e-9);
        assert_eq!(t.mean_speed, Some(6.0));
        assert!((t.flow_per_hour().unwrap() - 3600.0).abs() < 1e-9);
    }

    /// The headways are along the road, whatever the members' order: a
    /// member that fell behind the others gives no negative density.
    #[test]
    fn headways_do_not_depend_on_the_order() {
        let a = Traffic::from_members([(20.0, 5.0), (15.0, 6.0), (8.0, 7.0)].into_iter());
        let b = Traffic::from_members([(8.0, 7.0), (20.0, 5.0), (15.0, 6.0)].into_iter());
        assert_eq!(a, b);
        let c = Traffic::from_members([(5.0, 1.0), (5.0, 1.0)].into_iter());
        assert_eq!(c.density, None);
        assert_eq!(c.mean_speed, Some(1.0));
    }

    #[test]
    fn single_vehicle_has_no_density() {
        let t = Traffic::from_members([(20.0, 5.0)].into_iter());
        assert_eq!(t.density, None);
        assert_eq!(t.mean_speed, Some(5.0));
    }
}
