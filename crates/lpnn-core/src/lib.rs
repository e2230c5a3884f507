//! # lpnn-core
//!
//! The data model and the scene-independent algorithms of lpnn, the light-probe placement tool:
//! real L2 spherical harmonics ([`sh`]), the candidate lattice ([`candidates`]), the dense SH
//! field read back at arbitrary points ([`field`]), and the 30-float LPNN feature vector
//! ([`features`]). Ray casting is abstracted by [`ray::RayQuery`], implemented by the BVH of
//! `lpnn-bake`, so everything here is testable without a scene file.
//!
//! ```
//! use glam::Vec3;
//! use lpnn_core::sh::Sh9Rgb;
//!
//! // A constant sky of radiance 1 projects onto the DC term alone...
//! let mut sh = Sh9Rgb::ZERO;
//! let n = 4096;
//! for d in lpnn_core::sphere::fibonacci_sphere(n) {
//!     sh.add_radiance(d, Vec3::ONE, 4.0 * std::f32::consts::PI / n as f32);
//! }
//! // ...and a surface under it receives irradiance pi from every side.
//! let e = sh.irradiance(Vec3::Y);
//! assert!((e.x - std::f32::consts::PI).abs() < 1e-3);
//! ```
//!
//! Conventions, everywhere in lpnn: glTF's right-handed frame, +Y up, metres. SH arrays hold
//! *radiance* coefficients in the orthonormal real basis documented in [`sh`].

pub mod candidates;
pub mod error;
pub mod eval;
pub mod features;
pub mod field;
pub mod files;
pub mod layout;
pub mod neighbors;
pub mod placement;
pub mod progress;
pub mod ray;
pub mod reach;
pub mod rng;
pub mod sampler;
pub mod select;
pub mod sh;
pub mod sphere;
pub mod tetra;
