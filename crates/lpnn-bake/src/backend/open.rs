//! Where a bake runs, chosen as `lpnn bake --backend` chooses: [`open`] a [`Choice`], bake
//! through [`Opened::backend`], then ask [`Opened::fell_back`] whether the GPU failed midway.
//!
//! ```
//! use lpnn_bake::backend::open::{Choice, open, scene_bvh};
//! use lpnn_bake::{scene::import, trace::radiance::Tracer, trace::sky::Sky};
//!
//! let scene = import::load("../../../shared/scenes/PCCMExample.glb".as_ref())?;
//! let bvh = scene_bvh(&scene, Choice::Auto); // kept for a GPU upload only where one may run
//! let tracer = Tracer::new(&scene, &bvh, &Sky::None);
//! let opened = open(Choice::Auto, &tracer)?;
//! for w in &opened.warnings {
//!     eprintln!("warning: {w}");
//! }
//! // opened.backend() bakes; on a machine without a hardware GPU it is the CPU.
//! # assert!(!opened.backend().name().is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `Auto` takes a hardware GPU (Vulkan) when there is one and the CPU otherwise, or when the GPU
//! cannot open or take the scene (said in [`Opened::warnings`]), and finishes on the CPU if the
//! GPU fails during the bake ([`Opened::fell_back`]). It leaves out software adapters such as
//! lavapipe, which are slower than the CPU backend; `Gpu` takes them, and its failures are
//! errors. Built without the `gpu` feature, `Auto` is the CPU and `Gpu` an error.

#[cfg(feature = "gpu")]
use crate::backend::Fallback;
#[cfg(feature = "gpu")]
use crate::backend::gpu::{AdapterChoice, GpuBackend, GpuDevice, GpuError};
use crate::backend::{BakeBackend, CpuBackend};
use crate::bvh::SceneBvh;
use crate::scene::Scene;
use crate::trace::radiance::Tracer;

/// Why the asked-for backend cannot be had.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OpenError {
    #[cfg(feature = "gpu")]
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("this build of lpnn-bake has no GPU backend (its `gpu` feature is off)")]
    NotBuilt,
}

/// Where to bake.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Choice {
    /// A hardware GPU when there is one, the CPU otherwise or when the GPU fails.
    #[default]
    Auto,
    Cpu,
    /// Any Vulkan adapter, software ones (lavapipe) included; its failures are errors.
    Gpu,
}

impl Choice {
    /// Whether the scene's BVH must keep its binary tree for a GPU upload ([`scene_bvh`]).
    pub fn may_use_gpu(self) -> bool {
        match self {
            Choice::Cpu => false,
            #[cfg(feature = "gpu")]
            Choice::Gpu => true,
            #[cfg(feature = "gpu")]
            Choice::Auto => GpuDevice::hardware_present(),
            #[cfg(not(feature = "gpu"))]
            Choice::Gpu | Choice::Auto => false,
        }
    }
}

/// The BVH of `scene` for a bake on `choice`: the binary tree is kept only where a GPU may
/// upload it (rather than built twice).
pub fn scene_bvh(scene: &Scene, choice: Choice) -> SceneBvh {
    if choice.may_use_gpu() {
        SceneBvh::build_keeping_binary(scene)
    } else {
        SceneBvh::build(scene)
    }
}

enum Inner {
    Cpu(CpuBackend),
    #[cfg(feature = "gpu")]
    Auto(Fallback<GpuBackend>),
    #[cfg(feature = "gpu")]
    Gpu(GpuBackend),
}

/// A backend opened for one scene.
pub struct Opened {
    inner: Inner,
    /// Why `Auto` bakes on the CPU although a GPU was found (it could not open, or cannot take
    /// the scene), for the caller to show.
    pub warnings: Vec<String>,
}

impl Opened {
    /// The backend to bake with.
    pub fn backend(&self) -> &dyn BakeBackend {
        match &self.inner {
            Inner::Cpu(b) => b,
            #[cfg(feature = "gpu")]
            Inner::Auto(b) => b,
            #[cfg(feature = "gpu")]
            Inner::Gpu(b) => b,
        }
    }

    /// Why the GPU failed during the bake, if `Auto` finished it on the CPU.
    pub fn fell_back(&self) -> Option<String> {
        match &self.inner {
            #[cfg(feature = "gpu")]
            Inner::Auto(b) => b.fell_back(),
            _ => None,
        }
    }
}

/// Opens what `choice` asks for and uploads the traced scene; no device is opened for `Cpu`.
/// Only `Gpu` fails (no adapter, one that cannot take the scene, or a build without the GPU).
pub fn open(choice: Choice, tracer: &Tracer) -> Result<Opened, OpenError> {
    let mut warnings = Vec::new();
    let inner = match choice {
        Choice::Cpu => Inner::Cpu(CpuBackend),
        Choice::Gpu => any_gpu(tracer)?,
        Choice::Auto => hardware_or_cpu(tracer, &mut warnings),
    };
    Ok(Opened { inner, warnings })
}

#[cfg(feature = "gpu")]
fn any_gpu(tracer: &Tracer) -> Result<Inner, OpenError> {
    let dev = GpuDevice::open(AdapterChoice::Any)?;
    Ok(Inner::Gpu(GpuBackend::new(dev, tracer)?))
}

#[cfg(not(feature = "gpu"))]
fn any_gpu(_: &Tracer) -> Result<Inner, OpenError> {
    Err(OpenError::NotBuilt)
}

#[cfg(feature = "gpu")]
fn hardware_or_cpu(tracer: &Tracer, warnings: &mut Vec<String>) -> Inner {
    match GpuDevice::open(AdapterChoice::Hardware) {
        // No hardware GPU: the CPU, as asked.
        Err(GpuError::NoAdapter { .. }) => Inner::Cpu(CpuBackend),
        Err(e) => {
            warnings.push(format!("GPU unavailable ({e}); baking on the CPU"));
            Inner::Cpu(CpuBackend)
        }
        Ok(dev) => match GpuBackend::new(dev, tracer) {
            Ok(g) => Inner::Auto(Fallback::new(g)),
            Err(e) => {
                warnings.push(format!(
                    "the GPU cannot take this scene ({e}); baking on the CPU"
                ));
                Inner::Cpu(CpuBackend)
            }
        },
    }
}

#[cfg(not(feature = "gpu"))]
fn hardware_or_cpu(_: &Tracer, _: &mut Vec<String>) -> Inner {
    Inner::Cpu(CpuBackend)
}
