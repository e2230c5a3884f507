//! Delaunay tetrahedralization of probe positions and interpolation over it.
//!
//! [`Tetrahedralization::new`] never fails on a non-empty point set and says in its
//! [`Kind`] which case it met:
//! - [`Kind::Point`]: one distinct position, constant interpolation;
//! - [`Kind::Line`]: all positions collinear, piecewise-linear interpolation along the line;
//! - [`Kind::Plane`]: all positions coplanar, a 2D Delaunay triangulation (spade) in the plane's
//!   own frame, queries projected onto the plane;
//! - [`Kind::Volume`]: the 3D Delaunay tetrahedralization of [`delaunay3`], exact and
//!   symbolically perturbed, so regular grids give valid, positive cells.
//!
//! Exactly equal positions are merged (the first keeps its place) and reported in
//! [`Tetrahedralization::duplicates`]. Queries outside the hull get the weights of the
//! nearest point on the hull (clamped barycentrics on the nearest hull triangle, edge or
//! end point), so interpolated values never overshoot the data. Unity-style extrapolation
//! through open hull cells is not offered.
//!
//! Weights are in f64, sum to 1, and are never negative.

pub mod delaunay3;
pub mod exact;
pub mod predicates;

use delaunay3::{Delaunay3, INFINITE, Walk};
use glam::DVec3;
use predicates::{P3, collinear, orient};
use rayon::prelude::*;
use spade::{DelaunayTriangulation, HasPosition, Point2, PositionInTriangulation, Triangulation};

/// The input cannot be triangulated at all.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum TetraError {
    #[error("no points to triangulate")]
    Empty,
    #[error("point {0} is not finite")]
    NotFinite(usize),
    #[error("2D triangulation of the coplanar points failed: {0}")]
    Plane(String),
}

/// Interpolation weights of a query: up to four input point indices with weights summing to 1
/// (unused slots have weight 0 and repeat index 0's point).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    pub indices: [u32; 4],
    pub weights: [f64; 4],
    /// Whether the query lay outside the hull (weights are those of the nearest hull point).
    pub outside: bool,
}

impl Weights {
    /// The weighted sum of per-input-point SH (27 floats per probe): the interpolated field.
    pub fn interpolate(&self, values: &[crate::sh::Sh9Rgb]) -> crate::sh::Sh9Rgb {
        let mut s = crate::sh::Sh9Rgb::ZERO;
        for k in 0..4 {
            if self.weights[k] > 0.0 {
                s.lerp_add(&values[self.indices[k] as usize], self.weights[k] as f32);
            }
        }
        s
    }

    pub(crate) fn single(i: u32) -> Weights {
        Weights {
            indices: [i; 4],
            weights: [1.0, 0.0, 0.0, 0.0],
            outside: false,
        }
    }

    /// Weights normalised to a partition of unity, negatives (rounding) clamped to 0.
    pub(crate) fn normalised(indices: [u32; 4], mut w: [f64; 4], outside: bool) -> Weights {
        for x in &mut w {
            if x.is_nan() || *x <= 0.0 {
                *x = 0.0;
            }
        }
        let s: f64 = w.iter().sum();
        if s > 0.0 {
            for x in &mut w {
                *x /= s;
            }
        } else {
            w = [1.0, 0.0, 0.0, 0.0];
        }
        Weights {
            indices,
            weights: w,
            outside,
        }
    }
}

/// Which degenerate case the point set is.
#[derive(Clone, Debug)]
pub enum Kind {
    Point,
    /// Collinear: unique point indices sorted along the line, with their parameters.
    Line {
        origin: DVec3,
        direction: DVec3,
        order: Vec<(f64, u32)>,
    },
    /// Coplanar: the plane's frame and spade's triangulation of the projected points.
    Plane(Box<PlaneCase>),
    Volume(Delaunay3),
}

/// The coplanar case.
#[derive(Clone, Debug)]
pub struct PlaneCase {
    pub origin: DVec3,
    pub u: DVec3,
    pub v: DVec3,
    pub triangulation: DelaunayTriangulation<PlaneVertex>,
}

/// A projected point and its unique index.
#[derive(Clone, Copy, Debug)]
pub struct PlaneVertex {
    pub position: Point2<f64>,
    pub id: u32,
}

impl HasPosition for PlaneVertex {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.position
    }
}

/// A triangulated point set ready for interpolation.
#[derive(Clone, Debug)]
pub struct Tetrahedralization {
    /// Distinct positions, in order of first appearance.
    pub unique: Vec<DVec3>,
    /// For each unique position, the input index that holds it.
    pub unique_to_input: Vec<u32>,
    /// Pairs (dropped input index, kept input index) of merged duplicates.
    pub duplicates: Vec<(u32, u32)>,
    pub kind: Kind,
}

impl Tetrahedralization {
    /// Triangulates `points`; `seed` orders the insertion (the result is a valid Delaunay
    /// triangulation of the perturbed points whatever the seed).
    pub fn new(points: &[DVec3], seed: u64) -> Result<Tetrahedralization, TetraError> {
        if points.is_empty() {
            return Err(TetraError::Empty);
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(TetraError::NotFinite(i));
        }
        // Merge exact duplicates.
        let mut sorted: Vec<u32> = (0..points.len() as u32).collect();
        sorted.sort_by(|a, b| {
            let (p, q) = (points[*a as usize], points[*b as usize]);
            p.x.total_cmp(&q.x)
                .then(p.y.total_cmp(&q.y))
                .then(p.z.total_cmp(&q.z))
                .then(a.cmp(b))
        });
        let mut keep = vec![true; points.len()];
        let mut duplicates = Vec::new();
        for w in sorted.windows(2) {
            if points[w[0] as usize] == points[w[1] as usize] {
                // Runs of equal points: each later one refers to the run's first (lowest index).
                let first = duplicates
                    .iter()
                    .rev()
                    .find(|(d, _)| *d == w[0])
                    .map_or(w[0], |(_, k)| *k);
                keep[w[1] as usize] = false;
                duplicates.push((w[1], first));
            }
        }
        duplicates.sort_unstable();
        let unique_to_input: Vec<u32> = (0..points.len() as u32)
            .filter(|i| keep[*i as usize])
            .collect();
        let unique: Vec<DVec3> = unique_to_input
            .iter()
            .map(|i| points[*i as usize])
            .collect();
        let kind = classify_and_build(&unique, seed)?;
        Ok(Tetrahedralization {
            unique,
            unique_to_input,
            duplicates,
            kind,
        })
    }

    /// Number of finite tetrahedra (0 unless the kind is a volume).
    pub fn tetrahedron_count(&self) -> usize {
        match &self.kind {
            Kind::Volume(d) => d.finite_cells().count(),
            _ => 0,
        }
    }

    /// Weights of `q`; `hint` is a cell to start the walk from (the previous answer's, as
    /// engines cache per object), updated to the cell found.
    pub fn weights(&self, q: DVec3, hint: &mut u32) -> Weights {
        let w = match &self.kind {
            Kind::Point => Weights::single(0),
            Kind::Line {
                origin,
                direction,
                order,
            } => line_weights(*origin, *direction, order, q),
            Kind::Plane(pc) => plane_weights(pc, q),
            Kind::Volume(d) => volume_weights(d, q, hint),
        };
        // Unique indices to input indices.
        Weights {
            indices: w.indices.map(|i| self.unique_to_input[i as usize]),
            ..w
        }
    }

    /// Weights of many queries, in query order: located in Morton order, in fixed chunks, so
    /// the result is the same whatever the number of threads.
    pub fn weights_batch(&self, queries: &[DVec3]) -> Vec<Weights> {
        let qp: Vec<P3> = queries.iter().map(|q| q.to_array()).collect();
        let (lo, scale) = delaunay3::morton_frame(&qp);
        let mut order: Vec<(u64, u32)> = qp
            .iter()
            .enumerate()
            .map(|(i, p)| (delaunay3::morton(p, &lo, &scale), i as u32))
            .collect();
        order.sort_unstable();
        let located: Vec<(u32, Weights)> = order
            .par_chunks(512)
            .flat_map_iter(|chunk| {
                let mut hint = 0u32;
                chunk
                    .iter()
                    .map(|(_, i)| (*i, self.weights(queries[*i as usize], &mut hint)))
                    .collect::<Vec<_>>()
            })
            .collect();
        let mut out = vec![Weights::single(0); queries.len()];
        for (i, w) in located {
            out[i as usize] = w;
        }
        out
    }
}

impl Tetrahedralization {
    /// The field of per-point `values` (SH, one per input point) interpolated at `at`, in
    /// query order (through [`Tetrahedralization::weights_batch`]).
    pub fn interpolate(
        &self,
        values: &[crate::sh::Sh9Rgb],
        at: &[DVec3],
    ) -> Vec<crate::sh::Sh9Rgb> {
        self.weights_batch(at)
            .iter()
            .map(|w| w.interpolate(values))
            .collect()
    }
}

/// The SH of probes (`positions`, `values`) interpolated at `at`: the one path from a set of
/// probes to the lighting it gives, which evaluation, the methods' costs and the job share.
pub fn interpolate_at(
    positions: &[DVec3],
    values: &[crate::sh::Sh9Rgb],
    at: &[DVec3],
    seed: u64,
) -> Result<Vec<crate::sh::Sh9Rgb>, TetraError> {
    Ok(Tetrahedralization::new(positions, seed)?.interpolate(values, at))
}

/// The mean of `cost` at the EPs `at` (references `reference`) of the probes' interpolation,
/// as [`crate::eval::EpCost::percent`] reports it.
pub fn cost_at(
    positions: &[DVec3],
    values: &[crate::sh::Sh9Rgb],
    at: &[DVec3],
    reference: &[crate::sh::Sh9Rgb],
    cost: &crate::eval::EpCost,
    seed: u64,
) -> Result<f64, TetraError> {
    let mean = interpolate_at(positions, values, at, seed)?
        .iter()
        .zip(reference)
        .map(|(a, r)| cost.cost(a, r))
        .sum::<f64>()
        / at.len().max(1) as f64;
    Ok(cost.percent(mean))
}

fn classify_and_build(u: &[DVec3], seed: u64) -> Result<Kind, TetraError> {
    let p: Vec<P3> = u.iter().map(|v| v.to_array()).collect();
    if p.len() == 1 {
        return Ok(Kind::Point);
    }
    // Find a non-collinear third point and a non-coplanar fourth.
    let (a, b) = (0usize, 1usize);
    let c = (2..p.len()).find(|&i| !collinear(&p[a], &p[b], &p[i]));
    let Some(c) = c else {
        let far = (1..p.len())
            .max_by(|i, j| {
                (u[*i] - u[0])
                    .length_squared()
                    .total_cmp(&(u[*j] - u[0]).length_squared())
            })
            .unwrap_or(1);
        let origin = u[0];
        let direction = (u[far] - origin).normalize();
        let mut order: Vec<(f64, u32)> = u
            .iter()
            .enumerate()
            .map(|(i, q)| ((*q - origin).dot(direction), i as u32))
            .collect();
        order.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        return Ok(Kind::Line {
            origin,
            direction,
            order,
        });
    };
    let d = (c + 1..p.len()).find(|&i| orient(&p[a], &p[b], &p[c], &p[i]) != 0);
    let Some(d) = d else {
        let origin = u[0];
        let e1 = (u[b] - origin).normalize();
        let n = e1.cross(u[c] - origin).normalize();
        let e2 = n.cross(e1);
        let verts: Vec<PlaneVertex> = u
            .iter()
            .enumerate()
            .map(|(i, q)| PlaneVertex {
                position: Point2::new((*q - origin).dot(e1), (*q - origin).dot(e2)),
                id: i as u32,
            })
            .collect();
        let triangulation = DelaunayTriangulation::bulk_load_stable(verts)
            .map_err(|e| TetraError::Plane(format!("{e:?}")))?;
        return Ok(Kind::Plane(Box::new(PlaneCase {
            origin,
            u: e1,
            v: e2,
            triangulation,
        })));
    };
    Ok(Kind::Volume(Delaunay3::build(
        p,
        [a as u32, b as u32, c as u32, d as u32],
        seed,
    )))
}

fn line_weights(origin: DVec3, dir: DVec3, order: &[(f64, u32)], q: DVec3) -> Weights {
    let t = (q - origin).dot(dir);
    let (first, last) = (order[0], order[order.len() - 1]);
    if t <= first.0 {
        return Weights {
            outside: t < first.0,
            ..Weights::single(first.1)
        };
    }
    if t >= last.0 {
        return Weights {
            outside: t > last.0,
            ..Weights::single(last.1)
        };
    }
    let k = order
        .partition_point(|x| x.0 <= t)
        .clamp(1, order.len() - 1);
    let (a, b) = (order[k - 1], order[k]);
    let s = ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0);
    Weights::normalised([a.1, b.1, a.1, a.1], [1.0 - s, s, 0.0, 0.0], false)
}

/// Closest point on segment ab to q, as (weight of a, weight of b, squared distance).
fn segment_closest(a: DVec3, b: DVec3, q: DVec3) -> (f64, f64, f64) {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((q - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (1.0 - t, t, (a + ab * t - q).length_squared())
}

fn plane_weights(pc: &PlaneCase, q: DVec3) -> Weights {
    let rel = q - pc.origin;
    let p2 = Point2::new(rel.dot(pc.u), rel.dot(pc.v));
    let tri = &pc.triangulation;
    let pos = |h: spade::handles::FixedVertexHandle| tri.vertex(h).data().position;
    let id = |h: spade::handles::FixedVertexHandle| tri.vertex(h).data().id;
    let to3 = |p: Point2<f64>| DVec3::new(p.x, p.y, 0.0);
    match tri.locate(p2) {
        PositionInTriangulation::OnVertex(v) => Weights::single(id(v)),
        PositionInTriangulation::OnEdge(e) => {
            let [a, b] = tri.directed_edge(e).vertices().map(|v| v.fix());
            let (wa, wb, _) = segment_closest(to3(pos(a)), to3(pos(b)), to3(p2));
            Weights::normalised([id(a), id(b), id(a), id(a)], [wa, wb, 0.0, 0.0], false)
        }
        PositionInTriangulation::OnFace(f) => {
            let face = tri.face(f);
            let vs = face.vertices().map(|v| v.fix());
            let w = face.barycentric_interpolation(p2);
            Weights::normalised(
                [id(vs[0]), id(vs[1]), id(vs[2]), id(vs[0])],
                [w[0], w[1], w[2], 0.0],
                false,
            )
        }
        PositionInTriangulation::OutsideOfConvexHull(_)
        | PositionInTriangulation::NoTriangulation => {
            // Nearest point on the hull polygon.
            let mut best = (f64::INFINITY, Weights::single(0));
            for e in tri.convex_hull() {
                let [a, b] = e.vertices().map(|v| v.fix());
                let (wa, wb, d2) = segment_closest(to3(pos(a)), to3(pos(b)), to3(p2));
                if d2 < best.0 {
                    best = (
                        d2,
                        Weights::normalised([id(a), id(b), id(a), id(a)], [wa, wb, 0.0, 0.0], true),
                    );
                }
            }
            best.1
        }
    }
}

/// Barycentric weights of the closest point to q on triangle abc, and its squared distance.
fn triangle_closest(a: DVec3, b: DVec3, c: DVec3, q: DVec3) -> ([f64; 3], f64) {
    // Ericson, Real-Time Collision Detection, 5.1.5.
    let (ab, ac, ap) = (b - a, c - a, q - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ([1.0, 0.0, 0.0], ap.length_squared());
    }
    let bp = q - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return ([0.0, 1.0, 0.0], bp.length_squared());
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return ([1.0 - v, v, 0.0], (a + ab * v - q).length_squared());
    }
    let cp = q - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return ([0.0, 0.0, 1.0], cp.length_squared());
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return ([1.0 - w, 0.0, w], (a + ac * w - q).length_squared());
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return ([0.0, 1.0 - w, w], (b + (c - b) * w - q).length_squared());
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (
        [1.0 - v - w, v, w],
        (a + ab * v + ac * w - q).length_squared(),
    )
}

fn volume_weights(d: &Delaunay3, q: DVec3, hint: &mut u32) -> Weights {
    let qp = q.to_array();
    let pts = &d.points;
    let mut c = (*hint as usize).min(d.cells.len() - 1);
    if d.cells[c].is_infinite() {
        c = d.finite_cells().next().map_or(0, |(i, _)| i as usize);
    }
    let found = match d.walk(&qp, c as u32, 0x2545_F491) {
        Walk::Inside(c) => Some(c as usize),
        Walk::Outside(_) => None,
        // Step cap reached (never seen): scan for a containing cell, else treat as outside.
        Walk::Lost(_) => d.finite_cells().find_map(|(i, cell)| {
            let inside = (0..4).all(|k| !delaunay3::beyond_face(pts, cell, k, &qp));
            inside.then_some(i as usize)
        }),
    };
    if let Some(c) = found {
        *hint = c as u32;
        let v = d.cells[c].vertices;
        return cell_weights(v, v.map(|i| DVec3::from_array(pts[i as usize])), q);
    }
    let first = d
        .cells
        .iter()
        .find(|c| !c.is_infinite())
        .map_or(0, |c| c.vertices[0]);
    let faces = d.hull.iter().map(|(f, _)| *f);
    match nearest_hull_face(faces, |i| DVec3::from_array(pts[i as usize]), q) {
        Some((face, w)) => {
            let c = &d.cells[d.hull[face].1 as usize];
            *hint = c.neighbors[c.vertices.iter().position(|x| *x == INFINITE).unwrap_or(0)];
            w
        }
        None => Weights::single(first),
    }
}

/// The barycentric weights of `q` in the tetrahedron of vertices `v` at `p` (q inside it):
/// each the volume of the tetrahedron with q in that vertex's place.
pub(crate) fn cell_weights(v: [u32; 4], p: [DVec3; 4], q: DVec3) -> Weights {
    let vol = |a: DVec3, b: DVec3, cc: DVec3, e: DVec3| (b - a).dot((cc - a).cross(e - a));
    let w = [
        vol(q, p[1], p[2], p[3]),
        vol(p[0], q, p[2], p[3]),
        vol(p[0], p[1], q, p[3]),
        vol(p[0], p[1], p[2], q),
    ];
    Weights::normalised(v, w, false)
}

/// Outside the hull: the weights of the nearest point on a hull face (of `faces`, vertices
/// at `point(i)`) that `q` is beyond (or on its edges): only those can hold the nearest
/// point; ties go to the first face. `None` when `q` is beyond no face (rounding at a
/// vertex). The face's index in `faces` comes with its weights.
pub(crate) fn nearest_hull_face(
    faces: impl Iterator<Item = [u32; 3]>,
    point: impl Fn(u32) -> DVec3,
    q: DVec3,
) -> Option<(usize, Weights)> {
    let mut best: Option<(f64, usize, [u32; 3], [f64; 3])> = None;
    for (i, f) in faces.enumerate() {
        let v = f.map(&point);
        let n = (v[1] - v[0]).cross(v[2] - v[0]);
        if n.dot(q - v[0]) < -1e-12 * n.length() * (q - v[0]).length() {
            continue;
        }
        let (w, d2) = triangle_closest(v[0], v[1], v[2], q);
        if best.is_none_or(|b| d2 < b.0) {
            best = Some((d2, i, f, w));
        }
    }
    best.map(|(_, i, f, w)| {
        (
            i,
            Weights::normalised([f[0], f[1], f[2], f[0]], [w[0], w[1], w[2], 0.0], true),
        )
    })
}
