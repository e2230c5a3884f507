//! The traced scene: the radiance integrator ([`radiance::Tracer`]) over the BVH, the
//! emitters it samples, the sky rays leave to, the lighting scenarios that relight one
//! geometry ([`scenario`]), and a path-traced preview camera.

pub mod emitters;
pub mod preview;
pub mod radiance;
pub mod scenario;
pub mod sky;

pub use radiance::Tracer;
