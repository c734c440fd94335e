//! `S_m`: the multilevel model. L1 [`wheel`], L1/L2 [`vehicle`], L2
//! [`platoon`] (interdistance law) and L3 [`traffic`]. Pure functions, no I/O,
//! no allocation in the step functions; generic over [`crate::real::Real`].

pub mod params;
pub mod platoon;
pub mod stability;
pub mod traffic;
pub mod vehicle;
pub mod wheel;

pub use params::{MotorParams, Params, PlatoonParams, VehicleParams};

/// Largest platoon the engine handles.
pub const MAX_VEHICLES: usize = 16;
