//! [`LaneReal`]: the number type the step loop (`sim::platoon_sim::Platoons`)
//! is generic over. A value holds one model variable of
//! [`LaneReal::WIDTH`] platoons, one per lane: the scalar floats (`f64`,
//! `f32`, the counting float) are the one-lane case, the SIMD kernel's
//! `engine::simd::Lanes` (and the baseline build's `SoftLanes`) hold 16 or
//! 32. What differs between lanes is data: masks ([`Mask`]) and `select`.

use crate::real::{Arith, Real};
use crate::rng::{box_muller, philox4x32_10, RngReal};
use std::ops::{Index, IndexMut};

/// One `bool` per lane of `L`.
pub type Mask<L> = <L as LaneReal>::Arr<bool>;

/// What the step loop needs beyond [`Arith`]: the lanes, one at a time.
pub trait LaneReal: Arith {
    /// Platoons per value.
    const WIDTH: usize;
    /// One lane's value.
    type Elem: RngReal;
    /// One `T` per lane (`[T; WIDTH]`).
    type Arr<T: Copy>: Copy + Index<usize, Output = T> + IndexMut<usize>;
    /// `[f(0), .., f(WIDTH - 1)]`.
    fn per_lane<T: Copy>(f: impl FnMut(usize) -> T) -> Self::Arr<T>;
    /// `x` in every lane.
    fn splat(x: Self::Elem) -> Self;
    /// `if m { a } else { b }` per lane.
    fn select(m: &Mask<Self>, a: Self, b: Self) -> Self;
    fn lane(&self, l: usize) -> Self::Elem;
    fn set_lane(&mut self, l: usize, x: Self::Elem);
    /// Lane `l` in `f64` (what the supervisor and the monitors read).
    #[inline(always)]
    fn lane_f64(&self, l: usize) -> f64 {
        self.lane(l).f64()
    }
    /// The two standard normals per lane of a sensor-noise block from the
    /// Philox counter and key words of each lane: current, speed
    /// (`sim::platoon_sim::noise_normals` along the lanes, the same bits).
    fn normals(ctr: &[Self::Arr<u32>; 4], key: &[Self::Arr<u32>; 2]) -> (Self, Self);
}

/// `L` with lane `l` `f(l)`: a value built lane by lane.
#[inline(always)]
pub fn lanes<L: LaneReal>(mut f: impl FnMut(usize) -> L::Elem) -> L {
    let mut x = L::c(0.0);
    for l in 0..L::WIDTH {
        x.set_lane(l, f(l));
    }
    x
}

/// Whether any lane of `m` is set.
#[inline(always)]
pub fn any<L: LaneReal>(m: &Mask<L>) -> bool {
    let mut any = false;
    for l in 0..L::WIDTH {
        any |= m[l];
    }
    any
}

/// `a[l] |= b[l]` in every lane.
#[inline(always)]
pub fn or_assign<L: LaneReal>(a: &mut Mask<L>, b: &Mask<L>) {
    for l in 0..L::WIDTH {
        a[l] |= b[l];
    }
}

/// The scalar floats: one lane.
impl<T: RngReal> LaneReal for T {
    const WIDTH: usize = 1;
    type Elem = T;
    type Arr<U: Copy> = [U; 1];
    #[inline(always)]
    fn per_lane<U: Copy>(mut f: impl FnMut(usize) -> U) -> [U; 1] {
        [f(0)]
    }
    #[inline(always)]
    fn splat(x: T) -> T {
        x
    }
    #[inline(always)]
    fn select(m: &[bool; 1], a: T, b: T) -> T {
        if m[0] {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn lane(&self, _l: usize) -> T {
        *self
    }
    #[inline(always)]
    fn set_lane(&mut self, _l: usize, x: T) {
        *self = x;
    }
    #[inline(always)]
    fn normals(ctr: &[[u32; 1]; 4], key: &[[u32; 1]; 2]) -> (T, T) {
        let w = philox4x32_10(ctr.map(|c| c[0]), key.map(|k| k[0]));
        (
            box_muller(T::open_uniform_from_u32(w[0]), T::uniform_from_u32(w[1])),
            box_muller(T::open_uniform_from_u32(w[2]), T::uniform_from_u32(w[3])),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-lane `normals` are `noise_normals` of the run's stream, in
    /// both precisions (the counter layout and the key words included).
    #[test]
    fn scalar_normals_are_the_noise_normals() {
        use crate::rng::{seed_key, stream_counter, streams};
        use crate::sim::platoon_sim::noise_normals;
        fn check<T: RngReal>(seed: u64, run: u64, block: u32) {
            let c = stream_counter(run, streams::SENSOR_NOISE, block);
            let k = seed_key(seed);
            let (a, b) = T::normals(&c.map(|w| [w]), &k.map(|w| [w]));
            let (x, y) = noise_normals::<T>(seed, run, block);
            assert_eq!(
                (a.f64().to_bits(), b.f64().to_bits()),
                (x.f64().to_bits(), y.f64().to_bits())
            );
        }
        for (seed, run) in [(0, 0), (5, 17), (u64::MAX, 1 << 40)] {
            for block in [0, 1, 12_345, u32::MAX] {
                check::<f32>(seed, run, block);
                check::<f64>(seed, run, block);
            }
        }
    }
}
