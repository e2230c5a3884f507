//! # lpnn-bake
//!
//! Baking for lpnn: glTF import ([`gltf_import`]), the BVH ([`bvh`]), candidate
//! classification ([`classify`]), the radiance integrator ([`radiance`]) behind the
//! [`backend::BakeBackend`] trait, the chain that turns a scene into candidates with SH and
//! features ([`pipeline`]), evaluation points ([`eval_points`]), and the whole job
//! ([`bake_job`]): what `lpnn bake` does, for engine tooling to link.
//!
//! ```
//! use lpnn_bake::bake_job::{BakeJob, JobTarget, bake_layout};
//! use lpnn_bake::{backend::CpuBackend, bvh::SceneBvh, gltf_import, pipeline::Progress};
//! use lpnn_bake::{radiance::Tracer, sky::Sky};
//! use lpnn_core::candidates::Density;
//! use lpnn_core::placement::greedy::Greedy;
//!
//! let scene = gltf_import::load("../../../shared/scenes/PCCMExample.glb".as_ref())?;
//! let bvh = SceneBvh::build(&scene);
//! // The traced scene (BVH, sky, emitter table), made once and shared by every stage.
//! let tracer = Tracer::new(&scene, &bvh, &Sky::None);
//! let mut job = BakeJob { target: JobTarget::Rt(0.75), ..BakeJob::default() };
//! job.chain.density = Density::Resolution(5);
//! job.chain.radiance.samples = 32;
//! job.eval.eps = 32;
//! // Any placement method; the learned one is `lpnn_score::Lpnn`.
//! let out = bake_layout(&tracer, &CpuBackend, &job, &Greedy, &Progress::quiet())?;
//! assert_eq!(out.layout.probes.len(), 31); // round(0.25 x 125 free candidates)
//! let json = out.layout.to_json(); // docs/layout.schema.json
//! # assert!(!json.is_empty());
//! println!("relative RMSE {:.3}", out.report.unwrap().layout.relative_rmse);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod backend;
pub mod bake_job;
pub mod bvh;
pub mod classify;
pub mod emitters;
pub mod eval_points;
pub mod gltf_import;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod open_backend;
pub mod output;
pub mod pipeline;
pub mod preview;
pub mod radiance;
pub mod scene;
pub mod sky;
