//! A small path-traced picture of the scene, to check that geometry, materials and lights were
//! read right. The camera is the scene's first perspective camera, or an automatic one inside
//! the bounds near the +Z side looking at the centre (closed levels are seen from within).
//! Exposure is automatic (the 95th percentile of luminance maps to 0.9), then sRGB-encoded.

use crate::scene::Camera;
use crate::trace::radiance::{PathStart, Tracer};
use glam::Vec3;
use lpnn_core::features::luminance;
use lpnn_core::progress::{Cancelled, Progress};
use lpnn_core::rng::{stage, stream};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;

/// Picture parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreviewSettings {
    pub width: u32,
    pub height: u32,
    /// Paths per pixel.
    pub spp: u32,
    pub bounces: u32,
    pub seed: u64,
}

impl Default for PreviewSettings {
    fn default() -> Self {
        PreviewSettings {
            width: 320,
            height: 240,
            spp: 16,
            bounces: 2,
            seed: 0,
        }
    }
}

/// The camera used for `tracer`'s scene.
pub fn preview_camera(tracer: &Tracer) -> Camera {
    if let Some(c) = tracer.scene.camera {
        return c;
    }
    let s = tracer.scene;
    let centre = (s.bounds_min + s.bounds_max) * 0.5;
    let ext = s.bounds_max - s.bounds_min;
    let position = centre + Vec3::new(0.0, 0.1 * ext.y, 0.45 * ext.z);
    let forward = (centre - position).try_normalize().unwrap_or(Vec3::NEG_Z);
    Camera {
        position,
        forward,
        up: Vec3::Y,
        yfov: 60f32.to_radians(),
    }
}

/// The picture a user asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct PreviewOptions {
    /// Image width in pixels (1 to 8192).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 320, value_parser = clap::value_parser!(u32).range(1..=8192)))]
    pub width: u32,
    /// Image height in pixels (1 to 8192).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 240, value_parser = clap::value_parser!(u32).range(1..=8192)))]
    pub height: u32,
    /// Paths per pixel (1 to 65536; width × height × spp at most 2^30 paths).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=65536)))]
    pub spp: u32,
}

impl PreviewOptions {
    pub fn settings(&self, bounces: u32, seed: u64) -> PreviewSettings {
        PreviewSettings {
            width: self.width,
            height: self.height,
            spp: self.spp,
            bounces,
            seed,
        }
    }
}

/// The most paths a preview traces (width x height x spp): beyond it a CPU takes hours.
pub const MAX_PATHS: u64 = 1 << 30;

/// Why a preview was not made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PreviewError {
    #[error(
        "{width}x{height} at {spp} paths per pixel is {paths} paths, more than 2^30 (hours on a CPU): fewer paths per pixel or a smaller picture"
    )]
    TooManyPaths {
        width: u32,
        height: u32,
        spp: u32,
        paths: u64,
    },
    #[error(transparent)]
    Cancelled(#[from] Cancelled),
}

/// The preview as PNG bytes, its size checked against [`MAX_PATHS`] first.
pub fn render_png(
    tracer: &Tracer,
    settings: &PreviewSettings,
    progress: &Progress,
) -> Result<Vec<u8>, PreviewError> {
    let paths = settings.width as u64 * settings.height as u64 * settings.spp as u64;
    if paths > MAX_PATHS {
        return Err(PreviewError::TooManyPaths {
            width: settings.width,
            height: settings.height,
            spp: settings.spp,
            paths,
        });
    }
    let px = render_linear(tracer, settings, progress)?;
    Ok(png(&px, settings.width, settings.height))
}

/// Renders linear RGB, row-major from the top-left, ticking a stage "preview" of one step a
/// row; a cancelled render stops tracing and returns [`Cancelled`].
pub fn render_linear(
    tracer: &Tracer,
    settings: &PreviewSettings,
    progress: &Progress,
) -> Result<Vec<Vec3>, Cancelled> {
    let cam = preview_camera(tracer);
    let (w, h) = (settings.width.max(1), settings.height.max(1));
    let right = cam.forward.cross(cam.up).try_normalize().unwrap_or(Vec3::X);
    let up = right.cross(cam.forward);
    let tan = (cam.yfov * 0.5).tan();
    let aspect = w as f32 / h as f32;
    let bar = progress.start("preview", Some(h as u64));
    let px = (0..w * h)
        .into_par_iter()
        .map(|i| {
            if progress.cancelled() {
                return Vec3::ZERO;
            }
            let (x, y) = (i % w, i / w);
            let mut rng = stream(settings.seed, stage::PREVIEW, i as u64);
            let spp = settings.spp.max(1) as usize;
            // The pixel's samples trace together, each path from its own stream.
            let mut starts = Vec::with_capacity(spp);
            let mut rngs = Vec::with_capacity(spp);
            for _ in 0..spp {
                let sx = (2.0 * (x as f32 + rng.random::<f32>()) / w as f32 - 1.0) * tan * aspect;
                let sy = (1.0 - 2.0 * (y as f32 + rng.random::<f32>()) / h as f32) * tan;
                starts.push(PathStart {
                    origin: cam.position,
                    dir: (cam.forward + right * sx + up * sy).normalize(),
                    dir_pdf: None,
                });
                rngs.push(Pcg64Mcg::seed_from_u64(rng.random()));
            }
            let sum: Vec3 = tracer
                .trace_paths(&starts, settings.bounces, &mut rngs)
                .into_iter()
                .sum();
            if x == 0 {
                bar.tick(1);
            }
            sum / spp as f32
        })
        .collect();
    progress.check()?;
    Ok(px)
}

/// Tone-mapped 8-bit sRGB.
pub fn to_srgb8(pixels: &[Vec3]) -> Vec<u8> {
    let mut lum: Vec<f32> = pixels
        .iter()
        .map(|p| luminance(*p))
        .filter(|l| l.is_finite())
        .collect();
    lum.sort_by(f32::total_cmp);
    let p95 = lum.get(lum.len() * 95 / 100).copied().unwrap_or(1.0);
    let scale = if p95 > 0.0 { 0.9 / p95 } else { 1.0 };
    let enc = |c: f32| {
        let c = (c * scale).clamp(0.0, 1.0);
        let s = if c <= 0.003_130_8 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0 + 0.5) as u8
    };
    pixels
        .iter()
        .flat_map(|p| [enc(p.x), enc(p.y), enc(p.z)])
        .collect()
}

/// PNG bytes of a rendered picture.
pub fn png(pixels: &[Vec3], width: u32, height: u32) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image::write_buffer_with_format(
        &mut out,
        &to_srgb8(pixels),
        width,
        height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .expect("PNG encoding into memory cannot fail");
    out.into_inner()
}
