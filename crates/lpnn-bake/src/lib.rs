//! # lpnn-bake
//!
//! Baking for lpnn, one folder per stage in the order the data flows (each uses only those
//! before it; `tests/structure.rs` checks it):
//!
//! 1. [`scene`]: the scene in memory and its glTF import ([`scene::import`]).
//! 2. [`bvh`]: the binned-SAH tree and the CPU traversal.
//! 3. [`trace`]: the radiance integrator ([`trace::Tracer`]), emissive triangles as lights, the
//!    sky, lighting scenarios ([`trace::scenario`]: one geometry lit several ways), the preview
//!    camera.
//! 4. [`backend`]: where probes are baked, behind the [`backend::BakeBackend`] trait: the CPU,
//!    the GPU (cargo feature `gpu`), the fallback, and [`backend::open`], which picks one.
//! 5. [`chain`]: candidates classified, baked to SH and turned into features.
//! 6. [`io`]: the file formats, and outputs checked before the work and written all-or-nothing.
//! 7. [`job`]: the whole job (what `lpnn bake` does) with its evaluation points.
//! 8. [`tiles`]: the job split into tiles for a farm (Slurm, Kubernetes), and merged.
//!
//! What `lpnn bake --scene level.glb --resolution 5 --samples 32 --eps 32 --rt 0.75` does,
//! with the same layout, bit for bit ([`Bake`]'s defaults are the command's):
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = lpnn_bake::Bake::new("../../../shared/scenes/PCCMExample.glb")
//!     .resolution(5)
//!     .samples(32)
//!     .eval_points(32)
//!     .rt(0.75)
//!     .run()?;
//! let layout = &run.output.layout; // positions, SH, tetrahedra: docs/layout.schema.json
//! assert_eq!(layout.probes.len(), 31); // round(0.25 x 125 free candidates)
//! std::fs::write(std::env::temp_dir().join("layout.json"), layout.to_json())?;
//! // Lighting at any point, walking the stored tetrahedra (no Delaunay at run time).
//! use lpnn_bake::lpnn_core::sampler::{Hint, Sampler};
//! let sampler = Sampler::new(layout)?;
//! let sh = sampler.sh_at(lpnn_bake::glam::DVec3::new(0.0, 1.0, 0.0), &mut Hint::default());
//! println!("{run}\nSH at (0, 1, 0): {:?}", sh.coeffs[0]);
//! # Ok(()) }
//! ```
//!
//! The stages are public too: [`job::bake_layout`] takes a traced scene, a backend and any
//! placement method ([`lpnn_core::placement::PlacementMethod`]).
//!
//! Cargo features, on by default: `gpu` (the wgpu backend) and `learned` (the ONNX scorer,
//! through `lpnn-score` and onnxruntime). Without `learned` the default method is greedy.

// In the order the data flows: each module uses only those above it.
pub mod backend;
pub mod bvh;
pub mod chain;
pub mod io;
pub mod job;
pub mod tiles;

pub use job::builder::{Bake, BakeRun};
pub use job::error::RunError;
// The vector types of every position and colour in the API.
pub use glam;
pub use lpnn_core;
pub mod scene;
pub mod trace;
