//! # lpnn-bake
//!
//! Baking for lpnn, one folder per stage in the order the data flows (each uses only those
//! before it; `tests/structure.rs` checks it):
//!
//! 1. [`scene`]: the scene in memory and its glTF import ([`scene::import`]).
//! 2. [`bvh`]: the binned-SAH tree and the CPU traversal.
//! 3. [`trace`]: the radiance integrator ([`trace::Tracer`]), emissive triangles as lights, the
//!    sky, the preview camera.
//! 4. [`backend`]: where probes are baked, behind the [`backend::BakeBackend`] trait: the CPU,
//!    the GPU (cargo feature `gpu`), the fallback, and [`backend::open`], which picks one.
//! 5. [`chain`]: candidates classified, baked to SH and turned into features.
//! 6. [`io`]: the file formats, and outputs checked before the work and written all-or-nothing.
//! 7. [`job`]: the whole job (what `lpnn bake` does) with its evaluation points.
//!
//! ```
//! use lpnn_bake::job::{BakeJob, JobTarget, bake_layout};
//! use lpnn_bake::{backend::CpuBackend, bvh::SceneBvh, scene::import, chain::Progress};
//! use lpnn_bake::{trace::radiance::Tracer, trace::sky::Sky};
//! use lpnn_core::candidates::Density;
//! use lpnn_core::placement::greedy::Greedy;
//!
//! let scene = import::load("../../../shared/scenes/PCCMExample.glb".as_ref())?;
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

// In the order the data flows: each module uses only those above it.
pub mod backend;
pub mod bvh;
pub mod chain;
pub mod io;
pub mod job;
pub mod scene;
pub mod trace;
