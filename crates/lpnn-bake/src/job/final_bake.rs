//! The final bake: the kept probes baked again with more directions than the candidates had.
//!
//! Candidates are baked with few directions (256 by default): enough to rank them, but the
//! layout an engine reads then carries their Monte Carlo noise, and on levels lit through small
//! openings that noise is most of the error left (docs/reach.md). Every probe kept is a
//! candidate, so its SH can be baked again at the quality a level ships with, for the kept
//! probes only: at R_t 0.9 a final bake of 4096 directions costs 1.6x the candidates' bake of
//! 256 (0.1 x 16). The placement is not changed by it (it was made from the candidates' SH);
//! the layout's SH and its error are.
//!
//! Each probe's random stream is named by its index in the whole candidate lattice, in a range
//! of its own ([`FINAL_STREAMS`]): its noise is independent of its candidate bake's and of the
//! EPs', and the same probe gets the same bits in a single bake and in a tile of a tiled one.

use crate::backend::BakeBackend;
use crate::chain::{ChainError, ChainSettings, bake_batched, check_samples};
use crate::job::{BakeOutput, JobError, Prepared, check_report};
use crate::trace::radiance::{RadianceSettings, Tracer};
use glam::DVec3;
use lpnn_core::eval::CostMode;
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::Tetrahedralization;
use std::time::Instant;

/// Random streams of the final bake start here: the candidates' are numbered from 0, the EPs'
/// from 2^40 and their noise floor's re-bake from 2^41 (`eval_points`).
pub const FINAL_STREAMS: u64 = 3 << 40;

/// Refuses a final bake's directions that no bake takes (outside 1 to
/// [`lpnn_core::sphere::MAX_SAMPLES`]); `None`, no final bake, passes. Runs check it before any
/// work, and [`FinalBake::bake`] again.
pub fn check_final_samples(samples: Option<u32>) -> Result<(), ChainError> {
    samples.map_or(Ok(()), |n| check_samples(n, "probe of the final bake"))
}

/// A final bake of the kept probes: `samples` directions each, under every lighting of
/// `tracers` (one per scenario, in order; they share the geometry), on `backend`.
#[derive(Clone, Copy)]
pub struct FinalBake<'t> {
    pub tracers: &'t [&'t Tracer<'t>],
    pub backend: &'t dyn BakeBackend,
    pub samples: u32,
}

impl FinalBake<'_> {
    /// Each lighting's SH (outer: scenario, inner: probe) at `positions` (world metres), the
    /// probes whose indices in the whole candidate lattice are `lattice_index` (their streams'
    /// names), with the bounces and seed of `chain`'s radiance bake.
    pub fn bake(
        &self,
        positions: &[DVec3],
        lattice_index: &[u64],
        chain: &ChainSettings,
        progress: &lpnn_core::progress::Progress,
    ) -> Result<Vec<Vec<Sh9Rgb>>, ChainError> {
        check_final_samples(Some(self.samples))?;
        // No lighting, no SH ([`FinalBake::apply`] refuses a count that is not the bake's).
        let Some(first) = self.tracers.first() else {
            return Ok(Vec::new());
        };
        let scene = first.scene;
        let local: Vec<_> = positions.iter().map(|p| scene.to_local(*p)).collect();
        let ids: Vec<u64> = lattice_index.iter().map(|g| FINAL_STREAMS + g).collect();
        let settings = RadianceSettings {
            samples: self.samples,
            ..chain.radiance
        };
        let n = (local.len() * self.tracers.len()) as u64;
        let bar = progress.start("final bake", Some(n));
        let baked = self
            .tracers
            .iter()
            .map(|tr| bake_batched(self.backend, tr, &local, &ids, &settings, progress, &bar))
            .collect::<Result<Vec<_>, _>>()?;
        for sh in &baked {
            if let Some(i) = sh
                .iter()
                .position(|s| s.coeffs.iter().flatten().any(|c| !c.is_finite()))
            {
                return Err(ChainError::NotFinite {
                    index: lattice_index[i] as usize,
                    position: positions[i],
                });
            }
        }
        Ok(baked)
    }

    /// `out`, a layout placed on `p`, with its probes' SH from this final bake and its error
    /// measured again at `p`'s EPs (the leaks are geometry's and stay). The provenance records
    /// the directions and the seconds; with several scenarios the headline report is the
    /// worst by `cost`, as [`crate::job::place`] chose it.
    pub fn apply(
        &self,
        p: &Prepared,
        out: &mut BakeOutput,
        cost: CostMode,
        seed: u64,
    ) -> Result<(), JobError> {
        if self.tracers.len() != 1 + p.more.len() {
            return Err(JobError::FinalBakeLightings {
                tracers: self.tracers.len(),
                lightings: 1 + p.more.len(),
            });
        }
        let t = Instant::now();
        let positions = out.layout.positions();
        let index: Vec<u64> = out.lattice_index.iter().map(|g| *g as u64).collect();
        let sh = self.bake(&positions, &index, &p.chain, &p.progress)?;
        if let Some(e) = &p.eval {
            let tetra = Tetrahedralization::new(&positions, seed)?;
            let refs: Vec<&[Sh9Rgb]> = sh.iter().map(Vec::as_slice).collect();
            // The probes stay where they were, so do the leaks `place` traced.
            let reports = crate::job::eval_points::reports_lit(&tetra, &refs, e, &out.hidden);
            reports.iter().try_for_each(check_report)?;
            out.report = crate::job::worst_report(&reports, cost);
            if !p.more.is_empty() {
                out.scenario_reports = reports;
            }
        }
        out.layout.replace_sh(&sh, &out.scenario_reports);
        let prov = &mut out.layout.provenance;
        prov.metrics = out.report;
        prov.final_samples = Some(self.samples);
        let s = t.elapsed().as_secs_f64();
        prov.timings.final_bake_s = s;
        prov.timings.total_s += s;
        Ok(())
    }
}
