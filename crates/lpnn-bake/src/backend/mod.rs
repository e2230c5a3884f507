//! Baking backends: where the probes' SH is computed. The CPU backend runs the integrator of
//! [`crate::trace::radiance`] on rayon's pool; the GPU backend ([`crate::backend::gpu`]) implements the same
//! trait, is tested against it, and falls back to it ([`Fallback`]).

#[cfg(feature = "gpu")]
pub mod gpu;
pub mod open;

#[cfg(feature = "gpu")]
use crate::backend::gpu::error::GpuError;
use crate::trace::radiance::{RadianceSettings, Tracer};
use glam::Vec3;
use lpnn_core::features::{FeatureHits, FeatureRays};
use lpnn_core::ray::{Hit, Ray, RayQuery};
use lpnn_core::sh::Sh9Rgb;
use rayon::prelude::*;
use std::sync::Mutex;

/// Progress: called with how many more points are done (from any thread).
pub type Tick<'a> = &'a (dyn Fn(u64) + Sync);

/// Why a backend could not bake (the CPU backend never fails).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BakeError {
    #[cfg(feature = "gpu")]
    #[error("GPU backend")]
    Gpu(#[from] GpuError),
}

/// Computes the SH of incoming radiance at many points, and traces batches of rays.
pub trait BakeBackend: Sync {
    /// What it runs on, for reports and provenance ("cpu", "gpu: NVIDIA H100 (Vulkan, discrete)").
    fn name(&self) -> String;

    /// SH at each point. `stream_ids[i]` names point i's random stream (its candidate index), so
    /// a point gets the same numbers whichever batch or thread bakes it. Calls `tick` as points
    /// are done.
    fn bake(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        tick: Tick,
    ) -> Result<Vec<Sh9Rgb>, BakeError>;

    /// The closest hit of every ray within its `t_max` (classification and normal-variance
    /// rays).
    fn closest_hits(&self, tracer: &Tracer, rays: &[Ray]) -> Result<Vec<Option<Hit>>, BakeError> {
        let mut hits = vec![None; rays.len()];
        rays.par_chunks(256)
            .zip(hits.par_chunks_mut(256))
            .for_each(|(r, h)| tracer.bvh.closest_hits(r, h));
        Ok(hits)
    }

    /// What candidates' feature rays find: per candidate, the closest hit of each normal ray
    /// and whether each occlusion ray hits within its length. The CPU traces one candidate's
    /// rays at a time (they start close together, so the tree stays in cache) and stops an
    /// occlusion ray at its first hit; the GPU traces them all as one batch of closest hits,
    /// which agrees.
    fn feature_hits(
        &self,
        tracer: &Tracer,
        rays: &[FeatureRays],
    ) -> Result<Vec<FeatureHits>, BakeError> {
        Ok(rays.par_iter().map(|r| r.trace(tracer.bvh)).collect())
    }
}

/// The multithreaded CPU backend.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

impl BakeBackend for CpuBackend {
    fn name(&self) -> String {
        "cpu".into()
    }

    fn bake(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        tick: Tick,
    ) -> Result<Vec<Sh9Rgb>, BakeError> {
        assert_eq!(points.len(), stream_ids.len(), "one stream id per point");
        Ok(points
            .par_iter()
            .zip(stream_ids.par_iter())
            .map(|(p, id)| {
                let sh = tracer.probe_sh(*p, *id, settings);
                tick(1);
                sh
            })
            .collect())
    }
}

/// A backend that hands any call its primary fails to the CPU, and from then on everything:
/// `--backend auto` on a GPU that runs out of memory, is lost or times out. The first failure
/// is kept for the caller to report once ([`Fallback::fell_back`]).
pub struct Fallback<B> {
    primary: B,
    failure: Mutex<Option<String>>,
}

impl<B: BakeBackend> Fallback<B> {
    pub fn new(primary: B) -> Self {
        Fallback {
            primary,
            failure: Mutex::new(None),
        }
    }

    /// Why it fell back to the CPU, if it did.
    pub fn fell_back(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    fn failed(&self) -> bool {
        self.failure
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
    }

    fn record(&self, e: BakeError) {
        self.failure
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get_or_insert_with(|| lpnn_core::error::chain(&e));
    }

    /// `call` on the primary until it first fails, on the CPU from that call on.
    fn either<T>(
        &self,
        call: impl Fn(&dyn BakeBackend) -> Result<T, BakeError>,
    ) -> Result<T, BakeError> {
        if !self.failed() {
            match call(&self.primary) {
                Ok(x) => return Ok(x),
                Err(e) => self.record(e),
            }
        }
        call(&CpuBackend)
    }
}

impl<B: BakeBackend> BakeBackend for Fallback<B> {
    fn name(&self) -> String {
        if self.failed() {
            format!("cpu (after {} failed)", self.primary.name())
        } else {
            self.primary.name()
        }
    }

    fn bake(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        tick: Tick,
    ) -> Result<Vec<Sh9Rgb>, BakeError> {
        // Points of dispatches that finished before the failure are ticked again by the CPU.
        self.either(|b| b.bake(tracer, points, stream_ids, settings, tick))
    }

    fn closest_hits(&self, tracer: &Tracer, rays: &[Ray]) -> Result<Vec<Option<Hit>>, BakeError> {
        self.either(|b| b.closest_hits(tracer, rays))
    }

    fn feature_hits(
        &self,
        tracer: &Tracer,
        rays: &[FeatureRays],
    ) -> Result<Vec<FeatureHits>, BakeError> {
        self.either(|b| b.feature_hits(tracer, rays))
    }
}
