//! Lighting at any point of a layout, at run time: what an engine does with the file.
//!
//! ```
//! use glam::{DVec3, Vec3};
//! use lpnn_core::layout::{Layout, Provenance};
//! use lpnn_core::sampler::{Hint, Sampler};
//! use lpnn_core::sh::Sh9Rgb;
//! use lpnn_core::tetra::Tetrahedralization;
//!
//! // Eight probes at the corners of a 1 m cube, lit more towards +x.
//! let corners: Vec<DVec3> = (0..8)
//!     .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64))
//!     .collect();
//! let sh: Vec<Sh9Rgb> = corners
//!     .iter()
//!     .map(|p| {
//!         let mut s = Sh9Rgb::ZERO;
//!         s.coeffs[0] = [1.0 + p.x as f32; 3];
//!         s
//!     })
//!     .collect();
//! let t = Tetrahedralization::new(&corners, 0)?;
//! let layout = Layout::new(&corners, &sh, &[0.0; 8], &t, Provenance::default());
//!
//! let sampler = Sampler::new(&layout)?;
//! let mut hint = Hint::default(); // one per moving object, kept between frames
//! let at = sampler.sh_at(DVec3::new(0.5, 0.5, 0.5), &mut hint);
//! assert!((at.coeffs[0][0] - 1.5).abs() < 1e-6);
//! let e = sampler.irradiance_at(DVec3::new(0.5, 0.5, 0.5), Vec3::Y, &mut hint);
//! assert!(e.x > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A volume layout is sampled by walking its **stored** tetrahedra from a hint (the cell the
//! previous lookup ended in), crossing the face the query lies beyond, with the exact
//! orientation predicate: no Delaunay is built, at load or per lookup. A query outside the
//! hull gets the weights of the nearest point on a hull triangle the query is beyond (the
//! stored `hull`, first triangle on ties), as [`crate::tetra`] does, so the sampler agrees with
//! what `lpnn eval` measured. Layouts of coplanar, collinear or coincident probes store no
//! cells: for those the sampler triangulates the probes once, at [`Sampler::new`].
//!
//! Weights are f64, sum to 1 and are never negative; SH is incoming radiance in the layout's
//! basis ([`crate::sh`]), irradiance is per unit area for a surface of the given normal.

use crate::layout::{Layout, LayoutError, Tetrahedron};
use crate::sh::Sh9Rgb;
use crate::tetra::predicates::orient;
use crate::tetra::{Tetrahedralization, Weights};
use glam::{DVec3, Vec3};

/// The cell a lookup starts from and ends in: keep one per moving object between lookups,
/// so that each walk is a few steps. Any value is valid (a stale one costs steps only).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Hint(pub u32);

/// A layout ready to be looked up.
#[derive(Clone, Debug)]
pub struct Sampler {
    positions: Vec<DVec3>,
    sh: Vec<Sh9Rgb>,
    how: How,
}

#[derive(Clone, Debug)]
enum How {
    /// The layout's own tetrahedra and hull.
    Walk {
        tetrahedra: Vec<Tetrahedron>,
        hull: Vec<[u32; 3]>,
    },
    /// A degenerate layout (no cells stored), triangulated once.
    Triangulated(Box<Tetrahedralization>),
}

impl Sampler {
    /// A sampler of `layout`, whose tetrahedra are taken as stored (a layout read with
    /// [`Layout::from_json`] has its indices checked; [`Layout::check_tetrahedra`] proves them
    /// Delaunay).
    pub fn new(layout: &Layout) -> Result<Sampler, LayoutError> {
        let positions = layout.positions();
        let sh = layout.sh()?;
        if positions.is_empty() {
            return Err(LayoutError::Structure("the layout has no probes".into()));
        }
        let how = if layout.kind == crate::layout::LayoutKind::Volume {
            if layout.tetrahedra.is_empty() || layout.hull.is_empty() {
                return Err(LayoutError::Structure(
                    "a volume layout without tetrahedra or hull".into(),
                ));
            }
            let n = positions.len() as u32;
            if let Some(i) = layout.hull.iter().position(|f| f.iter().any(|v| *v >= n)) {
                return Err(LayoutError::Structure(format!(
                    "hull[{i}]: vertex index out of range"
                )));
            }
            How::Walk {
                tetrahedra: layout.tetrahedra.clone(),
                hull: layout.hull.clone(),
            }
        } else {
            let t = Tetrahedralization::new(&positions, layout.provenance.seed)
                .map_err(|e| LayoutError::Structure(format!("probes: {e}")))?;
            How::Triangulated(Box::new(t))
        };
        Ok(Sampler { positions, sh, how })
    }

    /// The interpolation weights of `q` (world metres) over the probes (their indices in the
    /// layout); `hint` is updated to the cell the lookup ended in.
    pub fn weights(&self, q: DVec3, hint: &mut Hint) -> Weights {
        match &self.how {
            How::Triangulated(t) => t.weights(q, &mut hint.0),
            How::Walk { tetrahedra, hull } => self.walk(tetrahedra, hull, q, hint),
        }
    }

    /// The SH (incoming radiance) at `q`.
    pub fn sh_at(&self, q: DVec3, hint: &mut Hint) -> Sh9Rgb {
        self.weights(q, hint).interpolate(&self.sh)
    }

    /// Irradiance at `q` on a surface facing `normal` (unit, world axes).
    pub fn irradiance_at(&self, q: DVec3, normal: Vec3, hint: &mut Hint) -> Vec3 {
        self.sh_at(q, hint).irradiance(normal)
    }

    /// Whether `q` lies beyond face `k` of tetrahedron `t` (on the side away from vertex k).
    fn beyond(&self, t: &Tetrahedron, k: usize, q: &[f64; 3]) -> bool {
        let mut v = t.vertices.map(|i| self.positions[i as usize].to_array());
        v[k] = *q;
        orient(&v[0], &v[1], &v[2], &v[3]) < 0
    }

    fn walk(&self, tets: &[Tetrahedron], hull: &[[u32; 3]], q: DVec3, hint: &mut Hint) -> Weights {
        let qa = q.to_array();
        let mut c = (hint.0 as usize).min(tets.len() - 1);
        // A visibility walk terminates on a Delaunay tetrahedralization; the cap guards a
        // file whose cells are not one (then every cell is tried).
        let cap = 4 * tets.len() + 16;
        let mut inside = None;
        let mut outside = false;
        for step in 0..cap {
            let t = &tets[c];
            // The face to leave by, starting at a face that rotates with the step (a fixed
            // order can circle on degenerate configurations).
            let next = (0..4)
                .map(|j| (j + step) % 4)
                .find(|&k| self.beyond(t, k, &qa));
            match next {
                None => {
                    inside = Some(c);
                    break;
                }
                Some(k) if t.neighbors[k] < 0 => {
                    outside = true;
                    break;
                }
                Some(k) => c = t.neighbors[k] as usize,
            }
        }
        if inside.is_none() && !outside {
            inside = (0..tets.len()).find(|&i| (0..4).all(|k| !self.beyond(&tets[i], k, &qa)));
        }
        if let Some(c) = inside {
            hint.0 = c as u32;
            let v = tets[c].vertices;
            return crate::tetra::cell_weights(v, v.map(|i| self.positions[i as usize]), q);
        }
        hint.0 = c as u32;
        let point = |i: u32| self.positions[i as usize];
        match crate::tetra::nearest_hull_face(hull.iter().copied(), point, q) {
            Some((_, w)) => w,
            None => Weights::single(tets[0].vertices[0]),
        }
    }
}
