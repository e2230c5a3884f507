//! The LPNN feature vector of a candidate.
//!
//! The layout [`FeatureLayout::LPNN_UNITY_30_V1`] is the published prototype's
//! (`shared/peers/lpnn/NOTES.md`), 30 floats in this order:
//!
//! | floats | what |
//! |--------|------|
//! | 0..24  | diffuse shading (irradiance / π) of the field at the candidate, facing +x, −x, +y, −y, +z, −z **of Unity's left-handed frame**, as RGBA with A = 1 |
//! | 24     | luminance variance: 10 points at `p + u·r` (u a random unit vector, r = 1 m), each read in one random direction; luminance `0.2126 R + 0.7152 G + 0.0722 B`; population variance |
//! | 25     | normal variance: 10 rays from `p + d·r` back along `−d` (up to 5 m); `mean(1 − n·normalize(Σn))` over hit normals, 0 without hits |
//! | 26     | occlusion: fraction of 50 random rays of 10 m from `p` that hit |
//! | 27..30 | RGB variance: per channel, over the same 10 reads as the luminance variance |
//!
//! Unity's glTF importers turn glTF's right-handed frame into Unity's left-handed one by negating
//! one axis; which one depends on the importer ([`UnityAxisFlip`]). The prototype read a field
//! from a previous GI bake; we read our own dense field ([`crate::field::ShField`]). The counts,
//! radii and lengths are parameters ([`FeatureParams`]) with the prototype's values as defaults,
//! and every random draw comes from the candidate's seeded stream.

use crate::field::ShField;
use crate::ray::{Ray, RayQuery};
use crate::rng::{stage, stream};
use crate::sphere::random_unit_vector;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Which glTF axis Unity's importer negated when the training data was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnityAxisFlip {
    /// glTFast (Unity's own package): Unity x = −glTF x.
    X,
    /// UnityGLTF (Khronos): Unity z = −glTF z.
    Z,
}

/// A named, versioned feature layout: a model declares the layout it was trained on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FeatureLayout {
    pub name: &'static str,
    pub version: u32,
    pub len: usize,
}

impl FeatureLayout {
    /// The published prototype's 30-float layout.
    pub const LPNN_UNITY_30_V1: FeatureLayout = FeatureLayout {
        name: "lpnn-unity-30",
        version: 1,
        len: FEATURES,
    };
}

/// Floats in the [`FeatureLayout::LPNN_UNITY_30_V1`] vector.
pub const FEATURES: usize = 30;

/// One candidate's features.
pub type FeatureVector = [f32; FEATURES];

/// Parameters of the feature extraction; defaults are the prototype's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureParams {
    pub axis_flip: UnityAxisFlip,
    /// Reads for the luminance and RGB variance.
    pub variance_samples: u32,
    /// Radius of those reads, metres.
    pub variance_radius: f32,
    /// Rays for the normal variance.
    pub normal_rays: u32,
    /// Offset of their origins, metres.
    pub normal_radius: f32,
    /// Their length, metres.
    pub normal_ray_length: f32,
    /// Rays for the occlusion.
    pub occlusion_rays: u32,
    /// Their length, metres.
    pub occlusion_ray_length: f32,
    /// Seed of the random draws.
    pub seed: u64,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams {
            axis_flip: UnityAxisFlip::X,
            variance_samples: 10,
            variance_radius: 1.0,
            normal_rays: 10,
            normal_radius: 1.0,
            normal_ray_length: 5.0,
            occlusion_rays: 50,
            occlusion_ray_length: 10.0,
            seed: 0,
        }
    }
}

/// Rec. 709 luminance, as the prototype.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The six evaluation directions in glTF's frame, in Unity's order +x, −x, +y, −y, +z, −z.
pub fn unity_axes(flip: UnityAxisFlip) -> [Vec3; 6] {
    let (sx, sz) = match flip {
        UnityAxisFlip::X => (-1.0, 1.0),
        UnityAxisFlip::Z => (1.0, -1.0),
    };
    [
        Vec3::X * sx,
        Vec3::NEG_X * sx,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z * sz,
        Vec3::NEG_Z * sz,
    ]
}

/// The rays of one candidate's features, drawn from its stream: what a ray backend traces
/// before [`FeatureRays::finish`] makes the vector.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureRays {
    /// The candidate's position.
    pub p: Vec3,
    /// Where and in which direction the variance reads the field.
    reads: Vec<(Vec3, Vec3)>,
    /// The normal-variance rays (closest hits).
    pub normal: Vec<Ray>,
    /// The occlusion rays (any hit within their length).
    pub occlusion: Vec<Ray>,
}

/// What one candidate's feature rays found: the closest hit of each normal ray, and whether
/// each occlusion ray hits within its length.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureHits {
    pub normal: Vec<Option<crate::ray::Hit>>,
    pub occluded: Vec<bool>,
}

impl FeatureRays {
    /// Draws the rays of candidate `index` at `p`, in the order of the vector's floats.
    pub fn new(index: usize, p: Vec3, params: &FeatureParams) -> FeatureRays {
        let mut rng = stream(params.seed, stage::FEATURES, index as u64);
        let n = params.variance_samples.max(1) as usize;
        let reads = (0..n)
            .map(|_| {
                let q = p + random_unit_vector(&mut rng) * params.variance_radius;
                (q, random_unit_vector(&mut rng))
            })
            .collect();
        let normal = (0..params.normal_rays)
            .map(|_| {
                let d = random_unit_vector(&mut rng);
                Ray {
                    origin: p + d * params.normal_radius,
                    dir: -d,
                    t_max: params.normal_ray_length,
                }
            })
            .collect();
        let occlusion = (0..params.occlusion_rays.max(1))
            .map(|_| Ray {
                origin: p,
                dir: random_unit_vector(&mut rng),
                t_max: params.occlusion_ray_length,
            })
            .collect();
        FeatureRays {
            p,
            reads,
            normal,
            occlusion,
        }
    }

    /// What the rays find in `rays`, traced here (one candidate's rays start close together).
    pub fn trace(&self, rays: &impl RayQuery) -> FeatureHits {
        let mut normal = vec![None; self.normal.len()];
        rays.closest_hits(&self.normal, &mut normal);
        let mut occluded = vec![false; self.occlusion.len()];
        rays.occluded_many(&self.occlusion, &mut occluded);
        FeatureHits { normal, occluded }
    }

    /// The vector, from the field and what the rays found.
    pub fn finish(
        &self,
        field: &ShField,
        params: &FeatureParams,
        hits: &FeatureHits,
    ) -> FeatureVector {
        let (normal_hits, occluded) = (&hits.normal, &hits.occluded);
        assert!(normal_hits.len() == self.normal.len() && occluded.len() == self.occlusion.len());
        let mut out = [0.0f32; FEATURES];
        let here = field.sample(self.p);
        for (k, axis) in unity_axes(params.axis_flip).iter().enumerate() {
            let c = here.diffuse_shading(*axis);
            out[4 * k..4 * k + 4].copy_from_slice(&[c.x, c.y, c.z, 1.0]);
        }
        // Luminance and RGB variance over the same reads.
        let reads: Vec<Vec3> = self
            .reads
            .iter()
            .map(|(q, d)| field.sample(*q).diffuse_shading(*d))
            .collect();
        let lum: Vec<f32> = reads.iter().map(|c| luminance(*c)).collect();
        out[24] = population_variance(&lum);
        for ch in 0..3 {
            let v: Vec<f32> = reads.iter().map(|c| c[ch]).collect();
            out[27 + ch] = population_variance(&v);
        }
        let normals: Vec<Vec3> = normal_hits.iter().flatten().map(|h| h.normal).collect();
        out[25] = normal_variance(&normals);
        let hits = occluded.iter().filter(|b| **b).count();
        out[26] = hits as f32 / occluded.len() as f32;
        out
    }
}

/// The feature vector of the candidate with index `index` at position `p`, its rays traced by
/// `rays` ([`FeatureRays`] for batches traced elsewhere).
pub fn features(
    index: usize,
    p: Vec3,
    field: &ShField,
    rays: &impl RayQuery,
    params: &FeatureParams,
) -> FeatureVector {
    let r = FeatureRays::new(index, p, params);
    r.finish(field, params, &r.trace(rays))
}

/// Population variance (divide by n), 0 for fewer than one value.
pub fn population_variance(v: &[f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let n = v.len() as f64;
    let mean = v.iter().map(|x| *x as f64).sum::<f64>() / n;
    (v.iter().map(|x| (*x as f64 - mean).powi(2)).sum::<f64>() / n) as f32
}

/// `mean(1 − n·normalize(Σn))`, 0 without normals (or when they cancel out exactly).
pub fn normal_variance(normals: &[Vec3]) -> f32 {
    let sum: Vec3 = normals.iter().copied().sum();
    let Some(mean_dir) = sum.try_normalize() else {
        return if normals.is_empty() { 0.0 } else { 1.0 };
    };
    normals.iter().map(|n| 1.0 - n.dot(mean_dir)).sum::<f32>() / normals.len() as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidates::{CandidateClass, Density, Lattice};
    use crate::ray::Hit;
    use crate::sh::Sh9Rgb;

    /// A floor plane at y = 0 (front face up) and nothing else.
    struct Floor;
    impl RayQuery for Floor {
        fn closest_hit(&self, o: Vec3, d: Vec3, t_max: f32) -> Option<Hit> {
            if d.y.abs() < 1e-9 {
                return None;
            }
            let t = -o.y / d.y;
            (t > 0.0 && t <= t_max).then_some(Hit {
                t,
                triangle: 0,
                u: 0.0,
                v: 0.0,
                normal: Vec3::Y,
                front_face: d.y < 0.0,
            })
        }
        fn occluded(&self, o: Vec3, d: Vec3, t_max: f32) -> bool {
            self.closest_hit(o, d, t_max).is_some_and(|h| h.t < t_max)
        }
    }

    fn uniform_field(l: f32) -> ShField {
        let lat = Lattice::new(Vec3::splat(-3.0), Vec3::splat(3.0), Density::Spacing(1.0)).unwrap();
        let mut sh = Sh9Rgb::ZERO;
        sh.coeffs[0] = [l * (4.0 * std::f32::consts::PI).sqrt(); 3];
        ShField::new(
            lat,
            &vec![CandidateClass::Free; lat.len()],
            vec![sh; lat.len()],
        )
        .unwrap()
    }

    #[test]
    fn uniform_field_has_no_variance_and_unit_alpha() {
        let f = features(
            3,
            Vec3::new(0.0, 0.5, 0.0),
            &uniform_field(2.0),
            &Floor,
            &FeatureParams::default(),
        );
        for k in 0..6 {
            assert!(
                (f[4 * k] - 2.0).abs() < 1e-5,
                "diffuse shading of uniform L is L"
            );
            assert_eq!(f[4 * k + 3], 1.0);
        }
        assert!(f[24].abs() < 1e-9 && f[27..].iter().all(|v| v.abs() < 1e-9));
        // Every normal is +Y: no normal variance.
        assert!(f[25].abs() < 1e-6);
        // About half the rays from 0.5 m above an infinite floor hit it within 10 m.
        assert!(f[26] > 0.3 && f[26] < 0.7, "{}", f[26]);
    }

    #[test]
    fn features_are_deterministic_per_index() {
        let field = uniform_field(1.0);
        let p = Vec3::new(0.1, 0.4, 0.2);
        let params = FeatureParams::default();
        assert_eq!(
            features(7, p, &field, &Floor, &params),
            features(7, p, &field, &Floor, &params)
        );
    }

    #[test]
    fn unity_axes_flip() {
        assert_eq!(unity_axes(UnityAxisFlip::X)[0], Vec3::NEG_X);
        assert_eq!(unity_axes(UnityAxisFlip::Z)[4], Vec3::NEG_Z);
    }

    #[test]
    fn variance_helpers() {
        assert_eq!(population_variance(&[1.0, 3.0]), 1.0);
        assert_eq!(normal_variance(&[]), 0.0);
        let v = normal_variance(&[Vec3::X, Vec3::Y]);
        assert!((v - (1.0 - std::f32::consts::FRAC_1_SQRT_2)).abs() < 1e-6);
    }
}
