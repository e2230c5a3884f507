//! What a ray that leaves the scene sees.
//!
//! Equirectangular maps are indexed with +Y up: `u = 0.5 + atan2(d.x, −d.z) / 2π` (u = 0.5 looks
//! down −Z, glTF's forward), `v = acos(d.y) / π` (v = 0 at the zenith, first image row).

use glam::Vec3;
use std::f32::consts::PI;
use std::path::Path;

/// Environment radiance for escaping rays (linear RGB, the units of the scene's emission).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Sky {
    /// Black: the default, right for closed levels whose light comes from their own lights.
    #[default]
    None,
    /// The same radiance from every direction.
    Constant(Vec3),
    /// An equirectangular map.
    Equirect {
        width: usize,
        height: usize,
        texels: Vec<Vec3>,
    },
}

/// A sky that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct SkyError {
    pub path: std::path::PathBuf,
    pub message: String,
}

/// The most pixels an environment map may have (2^27: 16384 x 8192, 1.6 GB as f32 RGB): its
/// header's size is checked before any pixel is allocated.
pub const MAX_SKY_PIXELS: usize = 1 << 27;

impl Sky {
    /// A constant sky of linear RGB radiance `rgb`, or why it cannot be one: not finite,
    /// negative, or above [`crate::scene::MAX_RADIANCE`] (radiance is summed and squared in
    /// f32). Given in f64, so that a value beyond f32's range is refused as too bright rather
    /// than read as infinite.
    pub fn constant(rgb: [f64; 3]) -> Result<Sky, &'static str> {
        if rgb.iter().any(|x| !x.is_finite()) {
            return Err("radiance must be finite");
        }
        if rgb.iter().any(|x| *x < 0.0) {
            return Err("radiance cannot be negative");
        }
        if rgb.iter().any(|x| *x > crate::scene::MAX_RADIANCE as f64) {
            return Err(
                "radiance above 1e15 overflows the bake's f32 sums; scale the scene's light units down",
            );
        }
        Ok(Sky::Constant(Vec3::new(
            rgb[0] as f32,
            rgb[1] as f32,
            rgb[2] as f32,
        )))
    }

    /// Reads an equirectangular OpenEXR file (its first RGB(A) layer): a regular file of at
    /// most [`MAX_SKY_PIXELS`] pixels, each finite, non-negative and at most
    /// [`crate::scene::MAX_RADIANCE`].
    pub fn from_exr(path: &Path) -> Result<Sky, SkyError> {
        use exr::prelude::*;
        let fail = |message: String| SkyError {
            path: path.to_path_buf(),
            message,
        };
        if let Some(why) = lpnn_core::files::not_regular(path) {
            return Err(fail(why.to_string()));
        }
        let meta = exr::meta::MetaData::read_from_file(path, false)
            .map_err(|e| fail(format!("cannot read OpenEXR: {e}")))?;
        for (i, h) in meta.headers.iter().enumerate() {
            let (w, hh) = (h.layer_size.width(), h.layer_size.height());
            if w.checked_mul(hh).is_none_or(|n| n > MAX_SKY_PIXELS) {
                return Err(fail(format!(
                    "layer {i} is {w} x {hh} pixels, more than the {MAX_SKY_PIXELS} an environment map may have"
                )));
            }
        }
        let img = read_first_rgba_layer_from_file(
            path,
            |res, _| {
                (
                    res.width(),
                    res.height(),
                    vec![Vec3::ZERO; res.width() * res.height()],
                )
            },
            |(w, _, px), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
                px[pos.y() * *w + pos.x()] = Vec3::new(r, g, b);
            },
        )
        .map_err(|e| fail(format!("cannot read OpenEXR: {e}")))?;
        let (width, height, texels) = img.layer_data.channel_data.pixels;
        if width == 0 || height == 0 {
            return Err(fail("image is empty".into()));
        }
        if let Some(i) = texels
            .iter()
            .position(|t| !t.is_finite() || t.min_element() < 0.0)
        {
            return Err(fail(format!(
                "pixel ({}, {}) is negative or not finite",
                i % width,
                i / width
            )));
        }
        let most = crate::scene::MAX_RADIANCE;
        if let Some(i) = texels.iter().position(|t| t.max_element() > most) {
            return Err(fail(format!(
                "pixel ({}, {}) is {}, above the {most:e} the bake's f32 sums hold; scale the map down",
                i % width,
                i / width,
                texels[i]
            )));
        }
        Ok(Sky::Equirect {
            width,
            height,
            texels,
        })
    }

    /// Whether it is black everywhere (escaping rays need no lookup).
    pub fn is_black(&self) -> bool {
        match self {
            Sky::None => true,
            Sky::Constant(c) => *c == Vec3::ZERO,
            Sky::Equirect { .. } => false,
        }
    }

    /// Radiance arriving from direction `d` (unit, pointing away from the receiver).
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        match self {
            Sky::None => Vec3::ZERO,
            Sky::Constant(c) => *c,
            Sky::Equirect {
                width,
                height,
                texels,
            } => {
                let u = 0.5 + d.x.atan2(-d.z) / (2.0 * PI);
                let v = d.y.clamp(-1.0, 1.0).acos() / PI;
                let x = ((u * *width as f32) as usize).min(width - 1);
                let y = ((v * *height as f32) as usize).min(height - 1);
                texels[y * width + x]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equirect_orientation() {
        // Top row red, bottom row blue.
        let mut texels = vec![Vec3::X; 8];
        texels.extend(vec![Vec3::Z; 8]);
        let s = Sky::Equirect {
            width: 8,
            height: 2,
            texels,
        };
        assert_eq!(s.radiance(Vec3::Y), Vec3::X);
        assert_eq!(s.radiance(Vec3::NEG_Y), Vec3::Z);
    }

    #[test]
    fn reads_exr() {
        use exr::prelude::*;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sky.exr");
        write_rgb_file(&p, 4, 2, |_x, y| {
            if y == 0 {
                (1.0f32, 2.0f32, 3.0f32)
            } else {
                (0.0, 0.0, 0.5)
            }
        })
        .unwrap();
        let s = Sky::from_exr(&p).unwrap();
        assert_eq!(s.radiance(Vec3::Y), Vec3::new(1.0, 2.0, 3.0));
        // A header claiming 100000 x 100000 pixels is refused before any pixel is allocated.
        let mut bytes = std::fs::read(&p).unwrap();
        for attr in [&b"dataWindow\0box2i\0"[..], &b"displayWindow\0box2i\0"[..]] {
            let at = bytes
                .windows(attr.len())
                .position(|w| w == attr)
                .expect("a box2i attribute")
                + attr.len()
                + 4;
            // xMax and yMax of (xMin, yMin, xMax, yMax).
            bytes[at + 8..at + 12].copy_from_slice(&99_999i32.to_le_bytes());
            bytes[at + 12..at + 16].copy_from_slice(&99_999i32.to_le_bytes());
        }
        let huge = dir.path().join("huge.exr");
        std::fs::write(&huge, &bytes).unwrap();
        let e = Sky::from_exr(&huge).unwrap_err().to_string();
        assert!(
            e.contains("huge.exr") && e.contains("100000 x 100000"),
            "{e}"
        );
        // Pixels past what the bake's sums hold.
        let bright = dir.path().join("bright.exr");
        write_rgb_file(&bright, 2, 1, |_x, _y| (1e30f32, 0.0f32, 0.0f32)).unwrap();
        let e = Sky::from_exr(&bright).unwrap_err().to_string();
        assert!(e.contains("above the 1e15"), "{e}");
        // Not a file.
        let e = Sky::from_exr(dir.path()).unwrap_err().to_string();
        assert!(e.contains("folder"), "{e}");
        let bad = dir.path().join("not.exr");
        std::fs::write(&bad, b"nope").unwrap();
        let e = Sky::from_exr(&bad).unwrap_err();
        assert!(e.to_string().contains("not.exr"));
    }
}
