//! # lpnn-bake
//!
//! Baking for lpnn: glTF import ([`gltf_import`]), the BVH ([`bvh`]), candidate
//! classification ([`classify`]), the radiance integrator ([`radiance`]) behind the
//! [`backend::BakeBackend`] trait, and the chain that turns a scene into candidates with SH
//! and features ([`pipeline`]).

pub mod backend;
pub mod bake_job;
pub mod bvh;
pub mod classify;
pub mod emitters;
pub mod eval_points;
pub mod gltf_import;
pub mod output;
pub mod pipeline;
pub mod preview;
pub mod radiance;
pub mod scene;
pub mod sky;
