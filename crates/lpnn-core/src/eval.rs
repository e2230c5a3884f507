//! The error of a probe layout at evaluation points (EPs).
//!
//! Every method is judged the same way: the layout's SH is interpolated at each EP (over the
//! tetrahedralization of [`crate::tetra`]) and compared with a reference SH baked at the EP
//! itself. Metrics, all reported:
//! - **VVP21 cost** (Vardis, Vasilakis, Papaioannou 2021, as LumiProbes computes it):
//!   irradiance in the 26 directions of [`directions_26`], averaged into one colour per EP,
//!   converted to YCoCg; per channel `|x − y| / (|x| + |y|)` (0 when both are 0); channel
//!   weights Y 0.1, Co 0.45, Cg 0.45 ([`CostMode::Chrominance`], the default), or Y alone
//!   ([`CostMode::Luminance`]), or R, G, B a third each in RGB ([`CostMode::Rgb`]); averaged over
//!   EPs, in percent.
//! - **Relative RMSE** of irradiance over all EPs, the 26 directions and RGB:
//!   `sqrt(Σ |E − E_ref|² / Σ |E_ref|²)`.
//! - The **95th percentile** and the **maximum** of the per-EP VVP21 cost.
//!   The ratio is scale-free but unstable where a channel is near zero: in a grey scene Co and Cg
//!   are rounding noise and their ratios approach 1. That is the published metric, kept as it is.
//!   The luminance mode and the relative RMSE do not have this weakness.
//! - The **noise floor**: the same metrics between the reference and an independent re-bake of
//!   the EPs with another seed. An error below it cannot be told from Monte Carlo noise.

use crate::sh::Sh9Rgb;
use glam::{DVec3, Vec3};
use serde::Serialize;

/// The 26 directions: 6 axes, 8 cube diagonals, 12 edge directions (unit length).
pub fn directions_26() -> [Vec3; 26] {
    let mut out = [Vec3::ZERO; 26];
    let mut n = 0;
    for x in -1i32..=1 {
        for y in -1i32..=1 {
            for z in -1i32..=1 {
                if (x, y, z) != (0, 0, 0) {
                    out[n] = Vec3::new(x as f32, y as f32, z as f32).normalize();
                    n += 1;
                }
            }
        }
    }
    out
}

/// RGB to YCoCg.
pub fn ycocg(c: Vec3) -> Vec3 {
    Vec3::new(
        0.25 * c.x + 0.5 * c.y + 0.25 * c.z,
        0.5 * c.x - 0.5 * c.z,
        -0.25 * c.x + 0.5 * c.y - 0.25 * c.z,
    )
}

/// Channel weighting of the VVP21 cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostMode {
    Chrominance,
    Luminance,
    Rgb,
}

impl std::str::FromStr for CostMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "chrominance" => Ok(CostMode::Chrominance),
            "luminance" => Ok(CostMode::Luminance),
            "rgb" => Ok(CostMode::Rgb),
            _ => Err(format!("unknown cost {s:?}: chrominance, luminance or rgb")),
        }
    }
}

fn ratio(x: f32, y: f32) -> f64 {
    let d = x.abs() as f64 + y.abs() as f64;
    if d > 0.0 {
        (x - y).abs() as f64 / d
    } else {
        0.0
    }
}

/// The VVP21 cost of one EP, as a fraction (not percent).
pub fn vvp21_cost(layout: &Sh9Rgb, reference: &Sh9Rgb, mode: CostMode) -> f64 {
    let dirs = directions_26();
    let mean = |s: &Sh9Rgb| dirs.iter().map(|d| s.irradiance(*d)).sum::<Vec3>() / 26.0;
    let (a, b) = (mean(layout), mean(reference));
    match mode {
        CostMode::Chrominance => {
            let (a, b) = (ycocg(a), ycocg(b));
            0.1 * ratio(a.x, b.x) + 0.45 * ratio(a.y, b.y) + 0.45 * ratio(a.z, b.z)
        }
        CostMode::Luminance => ratio(ycocg(a).x, ycocg(b).x),
        CostMode::Rgb => (ratio(a.x, b.x) + ratio(a.y, b.y) + ratio(a.z, b.z)) / 3.0,
    }
}

/// The metrics of one comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    pub eps: usize,
    /// VVP21 cost, chrominance weights, percent.
    pub vvp21_percent: f64,
    pub vvp21_luminance_percent: f64,
    pub vvp21_rgb_percent: f64,
    /// Relative RMSE of irradiance over EPs x 26 directions x RGB.
    pub relative_rmse: f64,
    /// 95th percentile and maximum of the per-EP VVP21 cost, percent.
    pub p95_percent: f64,
    pub max_percent: f64,
}

/// Compares SH at the EPs (`layout[i]` against `reference[i]`).
pub fn metrics(layout: &[Sh9Rgb], reference: &[Sh9Rgb]) -> Metrics {
    assert_eq!(layout.len(), reference.len(), "one reference per EP");
    let n = layout.len();
    if n == 0 {
        return Metrics::default();
    }
    let mean = |mode| {
        100.0
            * layout
                .iter()
                .zip(reference)
                .map(|(a, b)| vvp21_cost(a, b, mode))
                .sum::<f64>()
            / n as f64
    };
    let mut per_ep: Vec<f64> = layout
        .iter()
        .zip(reference)
        .map(|(a, b)| 100.0 * vvp21_cost(a, b, CostMode::Chrominance))
        .collect();
    per_ep.sort_by(f64::total_cmp);
    let dirs = directions_26();
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (a, b) in layout.iter().zip(reference) {
        for d in dirs {
            let (ea, eb) = (a.irradiance(d), b.irradiance(d));
            num += (ea - eb).length_squared() as f64;
            den += eb.length_squared() as f64;
        }
    }
    Metrics {
        eps: n,
        vvp21_percent: mean(CostMode::Chrominance),
        vvp21_luminance_percent: mean(CostMode::Luminance),
        vvp21_rgb_percent: mean(CostMode::Rgb),
        relative_rmse: if den > 0.0 { (num / den).sqrt() } else { 0.0 },
        p95_percent: per_ep[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1],
        max_percent: per_ep[n - 1],
    }
}

/// A layout's metrics with the noise floor they must be read against.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Report {
    pub layout: Metrics,
    pub noise_floor: Metrics,
    /// The layout's VVP21 cost is below the noise floor's: the difference means nothing.
    pub below_noise_floor: bool,
}

impl Report {
    pub fn new(layout: Metrics, noise_floor: Metrics) -> Report {
        Report {
            below_noise_floor: layout.vvp21_percent <= noise_floor.vvp21_percent,
            layout,
            noise_floor,
        }
    }
}

/// Best-candidate (Mitchell) Poisson sampling of `n` EPs in the box `[lo, hi]`: each new EP is
/// the one of `candidates` free random points farthest from the EPs so far. `is_free(p, id)`
/// says whether a point is in free space (`id` names its random stream). Candidates that are
/// not free are redrawn, up to 64 rounds per EP; the result may have fewer EPs if the box is
/// almost all inside geometry.
pub fn best_candidate_eps(
    lo: DVec3,
    hi: DVec3,
    n: usize,
    candidates: usize,
    seed: u64,
    is_free: impl Fn(DVec3, u64) -> bool + Sync,
) -> Vec<DVec3> {
    use rand::Rng;
    use rayon::prelude::*;
    let mut rng = crate::rng::stream(seed, crate::rng::stage::EVAL, 0);
    let mut eps: Vec<DVec3> = Vec::with_capacity(n);
    let mut draw_id = 0u64;
    for _ in 0..n {
        let mut pool: Vec<DVec3> = Vec::new();
        for _round in 0..64 {
            let batch: Vec<(DVec3, u64)> = (0..candidates)
                .map(|_| {
                    draw_id += 1;
                    let t = DVec3::new(rng.random(), rng.random(), rng.random());
                    (lo + (hi - lo) * t, draw_id)
                })
                .collect();
            let free: Vec<DVec3> = batch
                .par_iter()
                .filter(|(p, id)| is_free(*p, *id))
                .map(|(p, _)| *p)
                .collect();
            pool.extend(free);
            if pool.len() >= candidates {
                pool.truncate(candidates);
                break;
            }
        }
        let best = pool.iter().copied().max_by(|a, b| {
            let da = eps
                .iter()
                .map(|e| (*e - *a).length_squared())
                .fold(f64::INFINITY, f64::min);
            let db = eps
                .iter()
                .map(|e| (*e - *b).length_squared())
                .fold(f64::INFINITY, f64::min);
            da.total_cmp(&db)
        });
        match best {
            Some(p) => eps.push(p),
            None => break,
        }
    }
    eps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(c: Vec3) -> Sh9Rgb {
        let mut s = Sh9Rgb::ZERO;
        s.add_radiance(Vec3::Y, c, 1.0);
        s.coeffs[0] = [c.x + 1.0, c.y + 1.0, c.z + 1.0];
        s
    }

    #[test]
    fn identical_fields_cost_nothing() {
        let a: Vec<Sh9Rgb> = (0..10).map(|i| sh(Vec3::new(i as f32, 1.0, 2.0))).collect();
        let m = metrics(&a, &a);
        assert_eq!(
            (m.vvp21_percent, m.relative_rmse, m.max_percent),
            (0.0, 0.0, 0.0)
        );
    }

    #[test]
    fn cost_grows_with_difference_and_is_bounded() {
        let base = Vec3::new(1.0, 3.0, 1.5);
        let r = sh(base);
        let mut last = 0.0;
        for k in 1..5 {
            let a = sh(base * (1.0 + 0.2 * k as f32));
            let c = vvp21_cost(&a, &r, CostMode::Chrominance);
            assert!(c > last && c <= 1.0, "k {k}: {c} after {last}");
            last = c;
        }
        assert_eq!(directions_26().len(), 26);
        assert!((ycocg(Vec3::ONE) - Vec3::new(1.0, 0.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn eps_are_spread_and_free() {
        let eps = best_candidate_eps(DVec3::ZERO, DVec3::splat(1.0), 50, 32, 3, |p, _| p.x < 0.5);
        assert_eq!(eps.len(), 50);
        assert!(eps.iter().all(|p| p.x < 0.5));
        let mut min_d = f64::INFINITY;
        for (i, a) in eps.iter().enumerate() {
            for b in &eps[i + 1..] {
                min_d = min_d.min((*a - *b).length());
            }
        }
        // 50 points in a 0.5 x 1 x 1 box: best-candidate keeps them well apart.
        assert!(min_d > 0.08, "{min_d}");
        assert_eq!(
            eps,
            best_candidate_eps(DVec3::ZERO, DVec3::splat(1.0), 50, 32, 3, |p, _| p.x < 0.5)
        );
    }
}
