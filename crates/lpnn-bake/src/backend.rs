//! Baking backends: where the probes' SH is computed. The CPU backend runs the integrator of
//! [`crate::radiance`] on rayon's pool; a GPU backend implements the same trait and is tested
//! against it.

use crate::radiance::{RadianceSettings, Tracer};
use glam::Vec3;
use indicatif::ProgressBar;
use lpnn_core::sh::Sh9Rgb;
use rayon::prelude::*;

/// Computes the SH of incoming radiance at many points.
pub trait BakeBackend: Sync {
    /// Short name for reports ("cpu").
    fn name(&self) -> &'static str;
    /// SH at each point. `stream_ids[i]` names point i's random stream (its candidate index), so
    /// a point gets the same numbers whichever batch or thread bakes it. Ticks `progress` once
    /// per point.
    fn bake(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        progress: &ProgressBar,
    ) -> Vec<Sh9Rgb>;
}

/// The multithreaded CPU backend.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

impl BakeBackend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }

    fn bake(
        &self,
        tracer: &Tracer,
        points: &[Vec3],
        stream_ids: &[u64],
        settings: &RadianceSettings,
        progress: &ProgressBar,
    ) -> Vec<Sh9Rgb> {
        assert_eq!(points.len(), stream_ids.len(), "one stream id per point");
        points
            .par_iter()
            .zip(stream_ids.par_iter())
            .map(|(p, id)| {
                let sh = tracer.probe_sh(*p, *id, settings);
                progress.inc(1);
                sh
            })
            .collect()
    }
}
