//! The error of a probe layout at evaluation points (EPs).
//!
//! Every method is judged the same way: the layout's SH is interpolated at each EP (over the
//! tetrahedralization of [`crate::tetra`]) and compared with a reference SH baked at the EP
//! itself. Metrics, all reported:
//! - **Display error**, the headline ([`CostMode::Display`]): irradiance in the 26 directions,
//!   exposed so that the scene's mean reference luminance maps to 1, tone mapped with Reinhard's
//!   `x / (1 + |x|)` (odd, so SH ringing below zero counts too), then the RMSE over EPs,
//!   directions and RGB, in percent of the display range. It is what a viewer sees after
//!   auto-exposure: an error in a dark corner counts in proportion to the scene's exposure, not
//!   to the corner's own tiny value (where VVP21's ratio calls it 100%), and an error on a
//!   bright hot spot saturates instead of dominating (as it does the relative RMSE). It is
//!   bounded on both sides (0 to 200%) and it is what greedy minimises by default: its per-EP
//!   cost is the mean squared tone-mapped difference, which adds up over EPs.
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
//! - **Leaks** ([`Leaks`]): per EP, the share of its interpolation weight that falls on probes
//!   geometry hides from it (light interpolated through a wall); the mean, the 95th percentile
//!   and the share of EPs above one half.

use crate::sh::Sh9Rgb;
use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};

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

/// A per-EP cost: the display error's, or one of the VVP21 cost's channel weightings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostMode {
    /// The tone-mapped squared error of the display error (the headline; see the module doc).
    #[default]
    Display,
    Chrominance,
    Luminance,
    Rgb,
}

impl CostMode {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            CostMode::Display => "display",
            CostMode::Chrominance => "chrominance",
            CostMode::Luminance => "luminance",
            CostMode::Rgb => "rgb",
        }
    }

    /// The VVP21 weighting this cost is, or `None` for the display error (which is not one).
    pub fn vvp21(self) -> Option<Vvp21Weights> {
        match self {
            CostMode::Display => None,
            CostMode::Chrominance => Some(Vvp21Weights::Chrominance),
            CostMode::Luminance => Some(Vvp21Weights::Luminance),
            CostMode::Rgb => Some(Vvp21Weights::Rgb),
        }
    }
}

/// How the VVP21 cost weighs the channels of the mean irradiance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Vvp21Weights {
    /// YCoCg with weights 0.1, 0.45, 0.45 (VVP21's own; weak in grey scenes).
    Chrominance,
    /// Y of YCoCg alone.
    Luminance,
    /// R, G and B alike.
    Rgb,
}

/// A cost name that is none of [`CostMode`]'s.
#[derive(Debug, thiserror::Error)]
#[error("unknown cost {0:?}: display, chrominance, luminance or rgb")]
pub struct UnknownCost(pub String);

/// The mean luminance of the reference irradiance over EPs and the 26 directions: the exposure
/// that maps the scene's average to 1 before tone mapping. Never below `f32::MIN_POSITIVE`, so a
/// black scene divides by a finite number.
pub fn exposure(reference: &[Sh9Rgb]) -> f32 {
    let dirs = directions_26();
    let sum: f64 = reference
        .iter()
        .flat_map(|s| dirs.iter().map(move |d| luminance(s.irradiance(*d)) as f64))
        .sum();
    let mean = sum / (reference.len() * dirs.len()).max(1) as f64;
    (mean as f32).max(f32::MIN_POSITIVE)
}

fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Reinhard's operator made odd: bounded in (-1, 1), identity near 0.
fn tone_map(x: f32) -> f32 {
    x / (1.0 + x.abs())
}

/// The display error's cost of one EP: the mean over the 26 directions and RGB of the squared
/// difference of tone-mapped irradiance, both exposed by `exposure` (see [`exposure`]).
pub fn display_cost(layout: &Sh9Rgb, reference: &Sh9Rgb, exposure: f32) -> f64 {
    let k = 1.0 / exposure;
    let mut sum = 0.0f64;
    for w in irradiance_weights_26() {
        let (a, b) = (layout.weighted_sum(w) * k, reference.weighted_sum(w) * k);
        for c in 0..3 {
            let e = tone_map(a[c]) - tone_map(b[c]);
            sum += (e * e) as f64;
        }
    }
    sum / (3 * 26) as f64
}

/// Per direction of [`directions_26`], the irradiance weights of the SH coefficients there
/// ([`crate::sh::lobe_weights`]), computed once: the same weights [`Sh9Rgb::irradiance`] forms,
/// so that the display cost has the same bits as through it.
fn irradiance_weights_26() -> &'static [[f32; 9]; 26] {
    static W: std::sync::OnceLock<[[f32; 9]; 26]> = std::sync::OnceLock::new();
    W.get_or_init(|| directions_26().map(|d| crate::sh::lobe_weights(d, crate::sh::COSINE_LOBE)))
}

/// A per-EP cost with what it needs besides the two SH (the display error's exposure), so that
/// an error-driven method can minimise the same figure the report shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpCost {
    pub mode: CostMode,
    /// See [`exposure`]; used by [`CostMode::Display`] only.
    pub exposure: f32,
}

impl EpCost {
    /// The cost `mode` at EPs whose reference SH is `reference`.
    pub fn new(mode: CostMode, reference: &[Sh9Rgb]) -> EpCost {
        EpCost {
            mode,
            exposure: exposure(reference),
        }
    }

    /// The cost of one EP. Mean costs over EPs add up: [`EpCost::percent`] turns a mean into the
    /// reported figure.
    pub fn cost(&self, layout: &Sh9Rgb, reference: &Sh9Rgb) -> f64 {
        match self.mode.vvp21() {
            None => display_cost(layout, reference, self.exposure),
            Some(w) => vvp21_cost(layout, reference, w),
        }
    }

    /// The reported percentage of a mean per-EP cost (the display error is a root mean square).
    pub fn percent(&self, mean_cost: f64) -> f64 {
        match self.mode {
            CostMode::Display => 100.0 * mean_cost.max(0.0).sqrt(),
            _ => 100.0 * mean_cost,
        }
    }
}

impl std::str::FromStr for CostMode {
    type Err = UnknownCost;
    fn from_str(s: &str) -> Result<Self, UnknownCost> {
        match s {
            "display" => Ok(CostMode::Display),
            "chrominance" => Ok(CostMode::Chrominance),
            "luminance" => Ok(CostMode::Luminance),
            "rgb" => Ok(CostMode::Rgb),
            _ => Err(UnknownCost(s.to_string())),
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

/// The VVP21 cost of one EP, as a fraction (not percent). The display error is not a VVP21
/// weighting (it needs an exposure): [`EpCost`] serves every [`CostMode`].
pub fn vvp21_cost(layout: &Sh9Rgb, reference: &Sh9Rgb, weights: Vvp21Weights) -> f64 {
    let dirs = directions_26();
    let mean = |s: &Sh9Rgb| dirs.iter().map(|d| s.irradiance(*d)).sum::<Vec3>() / 26.0;
    let (a, b) = (mean(layout), mean(reference));
    match weights {
        Vvp21Weights::Chrominance => {
            let (a, b) = (ycocg(a), ycocg(b));
            0.1 * ratio(a.x, b.x) + 0.45 * ratio(a.y, b.y) + 0.45 * ratio(a.z, b.z)
        }
        Vvp21Weights::Luminance => ratio(ycocg(a).x, ycocg(b).x),
        Vvp21Weights::Rgb => (ratio(a.x, b.x) + ratio(a.y, b.y) + ratio(a.z, b.z)) / 3.0,
    }
}

/// The metrics of one comparison.
/// Read back from a layout file, a figure that an older version did not write is 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Metrics {
    pub eps: usize,
    /// The headline: display error (exposed, tone-mapped RMSE), percent of the display range.
    pub display_percent: f64,
    /// VVP21 cost, chrominance weights, percent.
    pub vvp21_percent: f64,
    pub vvp21_luminance_percent: f64,
    pub vvp21_rgb_percent: f64,
    /// Relative RMSE of irradiance over EPs x 26 directions x RGB.
    pub relative_rmse: f64,
    /// 95th percentile and maximum of the per-EP VVP21 cost (chrominance), percent.
    pub p95_percent: f64,
    pub max_percent: f64,
}

impl Metrics {
    /// The figure of `mode` (percent).
    pub fn percent(&self, mode: CostMode) -> f64 {
        match mode {
            CostMode::Display => self.display_percent,
            CostMode::Chrominance => self.vvp21_percent,
            CostMode::Luminance => self.vvp21_luminance_percent,
            CostMode::Rgb => self.vvp21_rgb_percent,
        }
    }
}

/// The 95th percentile of sorted, non-empty figures (the smallest that 95% do not exceed).
fn p95(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    sorted[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1]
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
        .map(|(a, b)| 100.0 * vvp21_cost(a, b, Vvp21Weights::Chrominance))
        .collect();
    per_ep.sort_by(f64::total_cmp);
    let dirs = directions_26();
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (a, b) in layout.iter().zip(reference) {
        for d in dirs {
            // Squared in f64: irradiance up to layout::MAX_SH squares past f32's range.
            let (ea, eb) = (a.irradiance(d).as_dvec3(), b.irradiance(d).as_dvec3());
            num += (ea - eb).length_squared();
            den += eb.length_squared();
        }
    }
    let display = EpCost::new(CostMode::Display, reference);
    let display_mean = layout
        .iter()
        .zip(reference)
        .map(|(a, b)| display.cost(a, b))
        .sum::<f64>()
        / n as f64;
    Metrics {
        eps: n,
        display_percent: display.percent(display_mean),
        vvp21_percent: mean(Vvp21Weights::Chrominance),
        vvp21_luminance_percent: mean(Vvp21Weights::Luminance),
        vvp21_rgb_percent: mean(Vvp21Weights::Rgb),
        relative_rmse: if den > 0.0 { (num / den).sqrt() } else { 0.0 },
        p95_percent: p95(&per_ep),
        max_percent: per_ep[n - 1],
    }
}

/// How much of a layout's interpolation leans on probes the EPs cannot see: light from the
/// other side of a wall. An EP's *hidden share* is the part of its interpolation weight (of
/// the tetrahedron's corners that interpolate it) on probes whose segment to the EP crosses
/// geometry, from 0 (it sees every probe it reads) to 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Leaks {
    /// Mean hidden share over the EPs (0 to 1).
    pub mean_share: f64,
    /// 95th percentile of the hidden share.
    pub p95_share: f64,
    /// Share of the EPs whose hidden share is above one half.
    pub above_half: f64,
}

impl Leaks {
    /// The summary of per-EP hidden shares (all zero for none).
    pub fn of(shares: &[f64]) -> Leaks {
        let n = shares.len();
        if n == 0 {
            return Leaks::default();
        }
        let mut sorted = shares.to_vec();
        sorted.sort_by(f64::total_cmp);
        Leaks {
            mean_share: shares.iter().sum::<f64>() / n as f64,
            p95_share: p95(&sorted),
            above_half: shares.iter().filter(|s| Leaks::over_half(**s)).count() as f64 / n as f64,
        }
    }

    /// Whether an EP with this hidden share reads more than half its light through walls (the
    /// points [`Leaks::above_half`] counts).
    pub fn over_half(share: f64) -> bool {
        share > 0.5
    }
}

/// One EP's hidden share: of `weights` (one per probe it reads), the part on probes for which
/// `hidden` holds. Only positive weights count; an EP that reads no weight hides nothing.
pub fn hidden_share(weights: &[(u32, f64)], hidden: impl Fn(u32) -> bool) -> f64 {
    // Folded from +0.0: an empty f64 `sum` is -0.0, which would print as "-0.0%".
    let total = weights.iter().fold(0.0, |a, (_, w)| a + w.max(0.0));
    if total <= 0.0 {
        return 0.0;
    }
    let behind = weights
        .iter()
        .filter(|(i, w)| *w > 0.0 && hidden(*i))
        .fold(0.0, |a, (_, w)| a + w);
    behind / total
}

/// A layout's metrics with the noise floor they must be read against.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub layout: Metrics,
    pub noise_floor: Metrics,
    /// The layout's display error is below the noise floor's: the difference means nothing.
    pub below_noise_floor: bool,
    /// Light through walls, where it was measured (absent from files written before it was).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leaks: Option<Leaks>,
}

impl Report {
    pub fn new(layout: Metrics, noise_floor: Metrics) -> Report {
        Report {
            below_noise_floor: layout.display_percent <= noise_floor.display_percent,
            layout,
            noise_floor,
            leaks: None,
        }
    }

    /// The report with its leaks measured.
    pub fn with_leaks(self, leaks: Leaks) -> Report {
        Report {
            leaks: Some(leaks),
            ..self
        }
    }
}

/// One line, headline first: `256 EPs: display 5.380% (noise floor 1.600%); VVP21
/// chrominance ...` (what `lpnn bake` prints after "error at").
impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (l, n) = (&self.layout, &self.noise_floor);
        write!(
            f,
            "{} EPs: display {:.3}% (noise floor {:.3}%){}; VVP21 chrominance {:.3}%, VVP21 RGB {:.3}%, relative RMSE {:.4} (noise floor {:.4}), per-EP VVP21 chrominance p95 {:.2}%, max {:.2}%",
            l.eps,
            l.display_percent,
            n.display_percent,
            if self.below_noise_floor {
                ", below the noise floor"
            } else {
                ""
            },
            l.vvp21_percent,
            l.vvp21_rgb_percent,
            l.relative_rmse,
            n.relative_rmse,
            l.p95_percent,
            l.max_percent,
        )?;
        if let Some(k) = &self.leaks {
            write!(
                f,
                "; hidden weight (leaks) mean {:.1}%, p95 {:.1}%, {:.1}% of EPs above half",
                100.0 * k.mean_share,
                100.0 * k.p95_share,
                100.0 * k.above_half
            )?;
        }
        Ok(())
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

    #[test]
    fn hidden_shares_and_their_summary() {
        let w = [(0, 0.5), (1, 0.25), (2, 0.25), (0, 0.0)];
        assert_eq!(hidden_share(&w, |_| false), 0.0);
        assert_eq!(hidden_share(&w, |i| i == 1), 0.25);
        // A zero weight repeating probe 0 does not count twice.
        assert_eq!(hidden_share(&w, |i| i == 0), 0.5);
        assert_eq!(hidden_share(&w, |_| true), 1.0);
        assert!(hidden_share(&[], |_| true).is_sign_positive());
        let shares: Vec<f64> = (0..100).map(|i| if i < 90 { 0.0 } else { 0.75 }).collect();
        let k = Leaks::of(&shares);
        assert!((k.mean_share - 0.075).abs() < 1e-12);
        assert_eq!((k.p95_share, k.above_half), (0.75, 0.1));
        assert_eq!(Leaks::of(&[]), Leaks::default());
        let line = Report::new(Metrics::default(), Metrics::default())
            .with_leaks(k)
            .to_string();
        assert!(
            line.ends_with("leaks) mean 7.5%, p95 75.0%, 10.0% of EPs above half"),
            "{line}"
        );
    }

    fn sh(c: Vec3) -> Sh9Rgb {
        let mut s = Sh9Rgb::ZERO;
        s.add_radiance(Vec3::Y, c, 1.0);
        s.coeffs[0] = [c.x + 1.0, c.y + 1.0, c.z + 1.0];
        s
    }

    fn grey(v: f32) -> Sh9Rgb {
        let mut s = Sh9Rgb::ZERO;
        s.coeffs[0] = [v; 3];
        s
    }

    #[test]
    fn every_cost_mode_is_its_own_cost() {
        let reference = vec![grey(1.0); 3];
        let mut tinted = grey(0.5);
        tinted.coeffs[0][0] = 0.9;
        let costs: Vec<f64> = [
            CostMode::Display,
            CostMode::Chrominance,
            CostMode::Luminance,
            CostMode::Rgb,
        ]
        .iter()
        .map(|m| EpCost::new(*m, &reference).cost(&tinted, &reference[0]))
        .collect();
        // Four modes, four different figures: none stands in for another.
        for i in 0..4 {
            for j in 0..i {
                assert!(costs[i] != costs[j], "{costs:?}");
            }
        }
        assert_eq!(CostMode::Display.vvp21(), None);
        assert_eq!(
            costs[3],
            vvp21_cost(&tinted, &reference[0], Vvp21Weights::Rgb)
        );
        assert_eq!("rgb".parse::<CostMode>().unwrap(), CostMode::Rgb);
        let e = "grey".parse::<CostMode>().unwrap_err().to_string();
        assert!(e.contains("\"grey\"") && e.contains("display"), "{e}");
    }

    #[test]
    fn display_error_has_the_analytic_value_and_is_bounded() {
        // Constant fields: the reference maps to x = 1 (T = 1/2), twice it to x = 2 (T = 2/3).
        let reference = vec![grey(1.0); 4];
        let m = metrics(&vec![grey(2.0); 4], &reference);
        assert!(
            (m.display_percent - 100.0 / 6.0).abs() < 1e-4,
            "{}",
            m.display_percent
        );
        // Any layout at all: at most 200% (tone-mapped values lie in (-1, 1)).
        let m = metrics(&vec![grey(-1e30); 4], &reference);
        assert!(m.display_percent <= 200.0 && m.display_percent > 100.0);
        assert_eq!(metrics(&reference, &reference).display_percent, 0.0);
        // A black scene: zero error, finite.
        let m = metrics(&vec![grey(0.0); 4], &vec![grey(0.0); 4]);
        assert_eq!(m.display_percent, 0.0);
    }

    #[test]
    fn display_error_weighs_dark_points_by_the_exposure() {
        // Two EPs: a bright one exact, a dark one (1% of the bright) off by 100%. VVP21 calls
        // the dark point's error 33% of the mean; the display error sees a dim corner.
        let reference = vec![grey(1.0), grey(0.01)];
        let layout = vec![grey(1.0), grey(0.0)];
        let m = metrics(&layout, &reference);
        assert!(m.vvp21_rgb_percent > 49.0, "{}", m.vvp21_rgb_percent);
        assert!(m.display_percent < 2.0, "{}", m.display_percent);
        let cost = EpCost::new(CostMode::Display, &reference);
        let mean =
            (cost.cost(&layout[0], &reference[0]) + cost.cost(&layout[1], &reference[1])) / 2.0;
        assert!((cost.percent(mean) - m.display_percent).abs() < 1e-9);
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
            let c = vvp21_cost(&a, &r, Vvp21Weights::Chrominance);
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
