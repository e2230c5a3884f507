//! Incremental 3D Delaunay tetrahedralization (Bowyer-Watson) on exact, perturbed predicates.
//!
//! Why our own: no permissive Rust crate triangulates a regular probe grid correctly. Its points
//! are cospherical everywhere, and qhull, `delaunay` and simple_delaunay_lib give flat
//! tetrahedra or fail there. TetGen is correct but AGPL.
//!
//! The method:
//! - An *infinite vertex* closes the hull: every hull face carries an infinite cell, so a point
//!   outside the hull is inserted like any other and the finite cells always tile exactly the
//!   convex hull.
//! - Conflicts use the exact, symbolically perturbed predicates of [`super::predicates`]. A
//!   finite cell conflicts when the point is inside its perturbed circumsphere. An infinite cell
//!   conflicts when the point is strictly beyond its hull face, or coplanar with it and inside
//!   its perturbed circumcircle. The perturbation is the same in both, so the cavity is always
//!   star-shaped from the new point and no flat cell is ever made.
//! - Insertion order is BRIO (random rounds of doubling size, from a seeded hash of the index)
//!   with Morton order inside each round. Points are located by a visibility walk from the
//!   last inserted cell, with a step cap and a scan of all cells as the guaranteed fallback.
//!
//! Cells store their vertices positively oriented (see [`super::predicates::orient`]).
//! `neighbors[k]` lies across the face opposite `vertices[k]`, as in CGAL.

use super::predicates::{P3, in_circle_coplanar, in_sphere, orient};

/// The infinite vertex's index.
pub const INFINITE: u32 = u32::MAX - 1;
/// No cell / a dead cell's vertices.
const NONE: u32 = u32::MAX;

/// A cell: four vertices (one may be [`INFINITE`]) and the cells across its faces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    pub vertices: [u32; 4],
    pub neighbors: [u32; 4],
}

impl Cell {
    /// Whether a vertex is the infinite one.
    pub fn is_infinite(&self) -> bool {
        self.vertices.contains(&INFINITE)
    }
}

/// A 3D Delaunay triangulation with its infinite cells.
#[derive(Clone, Debug)]
pub struct Delaunay3 {
    pub points: Vec<P3>,
    /// All cells, finite and infinite (dead slots removed at the end of construction).
    pub cells: Vec<Cell>,
    /// Hull triangles (outward-facing, counter-clockwise seen from outside) with their
    /// infinite cell.
    pub hull: Vec<([u32; 3], u32)>,
}

/// Where a visibility walk ended.
pub(crate) enum Walk {
    /// In this finite cell, which contains the point (possibly on its boundary).
    Inside(u32),
    /// In this infinite cell: the point is beyond its hull face.
    Outside(u32),
    /// Out of steps in this cell (never seen; callers fall back to a scan).
    Lost(u32),
}

/// Whether `p` lies on the side of face `k` of cell `c` away from vertex `k`, exactly.
pub(crate) fn beyond_face(pts: &[P3], c: &Cell, k: usize, p: &P3) -> bool {
    let v = c.vertices;
    let mut q = [&pts[0]; 4];
    for (i, slot) in q.iter_mut().enumerate() {
        if i != k {
            *slot = &pts[v[i] as usize];
        }
    }
    q[k] = p;
    orient(q[0], q[1], q[2], q[3]) < 0
}

impl Delaunay3 {
    /// Triangulates `points`, which must be distinct and not all coplanar; `first` are the
    /// indices of four of them spanning a positive volume.
    pub(crate) fn build(points: Vec<P3>, first: [u32; 4], seed: u64) -> Delaunay3 {
        let mut d = Delaunay3 {
            points,
            cells: Vec::new(),
            hull: Vec::new(),
        };
        d.init(first);
        let order = insertion_order(&d.points, first, seed);
        let mut hint = 0u32;
        let mut state = Scratch::default();
        for i in order {
            hint = d.insert(i, hint, &mut state);
        }
        d.compact();
        d
    }

    fn init(&mut self, f: [u32; 4]) {
        let p = &self.points;
        let mut v = f;
        if orient(
            &p[v[0] as usize],
            &p[v[1] as usize],
            &p[v[2] as usize],
            &p[v[3] as usize],
        ) < 0
        {
            v.swap(2, 3);
        }
        // Cell 0 is finite; cell k+1 is the infinite cell across its face k. An infinite cell
        // is "positive" when putting a point beyond its hull face in place of the infinite
        // vertex gives a positive cell, so the face is flipped (two finite vertices swapped).
        self.cells.push(Cell {
            vertices: v,
            neighbors: [1, 2, 3, 4],
        });
        for k in 0..4 {
            let mut iv = v;
            iv[k] = INFINITE;
            let others: Vec<usize> = (0..4).filter(|i| *i != k).collect();
            iv.swap(others[0], others[1]);
            // Across the hull face lies cell 0; across the face opposite finite vertex v_j lies
            // the infinite cell of face j.
            let neighbors = iv.map(|x| match v.iter().position(|y| *y == x) {
                Some(j) if x != INFINITE => j as u32 + 1,
                _ => 0,
            });
            self.cells.push(Cell {
                vertices: iv,
                neighbors,
            });
        }
    }

    fn conflict(&self, c: &Cell, p: &P3, pi: u32) -> bool {
        let pts = &self.points;
        match c.vertices.iter().position(|v| *v == INFINITE) {
            None => in_sphere(c.vertices.map(|v| &pts[v as usize]), c.vertices, p, pi),
            Some(k) => {
                let mut q = [p; 4];
                for i in 0..4 {
                    if i != k {
                        q[i] = &pts[c.vertices[i] as usize];
                    }
                }
                match orient(q[0], q[1], q[2], q[3]) {
                    s if s > 0 => true,
                    s if s < 0 => false,
                    _ => {
                        // The hull face's vertices in cell order (no allocation: lattices
                        // meet this tie on every flat side of their hull).
                        let f = [0, 1, 2].map(|i| c.vertices[i + (i >= k) as usize]);
                        in_circle_coplanar(
                            [
                                &pts[f[0] as usize],
                                &pts[f[1] as usize],
                                &pts[f[2] as usize],
                            ],
                            [f[0], f[1], f[2]],
                            p,
                            pi,
                        )
                    }
                }
            }
        }
    }

    /// Visibility walk from the finite cell `start` toward `p`: steps across any face that `p`
    /// lies strictly beyond (the faces tried in an order rotated by a generator seeded with
    /// `salt`, so the walk cannot cycle). Stops in the finite cell containing `p`, in the
    /// infinite cell of the hull face `p` is beyond, or, after more steps than cells, lost.
    pub(crate) fn walk(&self, p: &P3, start: u32, salt: usize) -> Walk {
        let mut c = start;
        let mut rot = salt;
        'walk: for _ in 0..4 * self.cells.len() + 64 {
            let cell = &self.cells[c as usize];
            if cell.is_infinite() {
                return Walk::Outside(c);
            }
            rot = rot.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            for s in 0..4 {
                let k = (s + (rot >> 16)) % 4;
                if beyond_face(&self.points, cell, k, p) {
                    c = cell.neighbors[k];
                    continue 'walk;
                }
            }
            return Walk::Inside(c);
        }
        Walk::Lost(c)
    }

    /// A cell in conflict with point `pi`, found by a visibility walk from `start`.
    fn locate_conflict(&self, pi: u32, start: u32) -> u32 {
        let p = &self.points[pi as usize];
        let mut c = start;
        if self.cells[c as usize].is_infinite() {
            c = self.cells[c as usize].neighbors[self.cells[c as usize]
                .vertices
                .iter()
                .position(|v| *v == INFINITE)
                .unwrap_or(0)];
        }
        let c = match self.walk(p, c, pi as usize) {
            Walk::Inside(c) | Walk::Outside(c) | Walk::Lost(c) => c,
        };
        if self.cells[c as usize].vertices[0] != NONE
            && self.conflict(&self.cells[c as usize], p, pi)
        {
            return c;
        }
        // Fallback: any live cell in conflict (exists for every new, distinct point).
        (0..self.cells.len() as u32)
            .find(|&i| {
                self.cells[i as usize].vertices[0] != NONE
                    && self.conflict(&self.cells[i as usize], p, pi)
            })
            .expect("a new point conflicts with some cell")
    }

    fn insert(&mut self, pi: u32, hint: u32, s: &mut Scratch) -> u32 {
        let start = self.locate_conflict(pi, hint);
        let p = self.points[pi as usize];
        // Cavity: the connected conflicting cells. `mark`: 0 untested, 1 in conflict, 2 tested
        // and not in conflict (a neighbour of several cavity cells is tested once).
        s.cavity.clear();
        s.boundary.clear();
        s.tested.clear();
        s.mark.resize(self.cells.len(), 0);
        s.stack.clear();
        s.stack.push(start);
        s.mark[start as usize] = 1;
        while let Some(c) = s.stack.pop() {
            s.cavity.push(c);
            for k in 0..4 {
                let n = self.cells[c as usize].neighbors[k];
                match s.mark[n as usize] {
                    1 => continue,
                    2 => s.boundary.push((c, k as u8, n)),
                    _ => {
                        if self.conflict(&self.cells[n as usize], &p, pi) {
                            s.mark[n as usize] = 1;
                            s.stack.push(n);
                        } else {
                            s.mark[n as usize] = 2;
                            s.tested.push(n);
                            s.boundary.push((c, k as u8, n));
                        }
                    }
                }
            }
        }
        for &n in &s.tested {
            s.mark[n as usize] = 0;
        }
        // New cells: each boundary face with its conflicting cell's vertex replaced by p.
        s.new_cells.clear();
        for &(c, k, outside) in &s.boundary {
            let mut v = self.cells[c as usize].vertices;
            v[k as usize] = pi;
            let mut nb = [NONE; 4];
            nb[k as usize] = outside;
            let id = match s.free.pop() {
                Some(id) => {
                    self.cells[id as usize] = Cell {
                        vertices: v,
                        neighbors: nb,
                    };
                    id
                }
                None => {
                    self.cells.push(Cell {
                        vertices: v,
                        neighbors: nb,
                    });
                    s.mark.push(0);
                    (self.cells.len() - 1) as u32
                }
            };
            // The outside cell now points back at the new one.
            let out = &mut self.cells[outside as usize];
            let back = out
                .neighbors
                .iter()
                .position(|x| *x == c)
                .expect("adjacency is symmetric");
            out.neighbors[back] = id;
            s.new_cells.push((id, k));
        }
        // Link new cells to each other across faces through p: keyed by the two vertices
        // other than p and the one opposite the face.
        s.edges.clear();
        for &(id, kp) in &s.new_cells {
            let v = self.cells[id as usize].vertices;
            for j in 0..4 {
                if j == kp as usize {
                    continue;
                }
                let mut e = [NONE; 2];
                let mut m = 0;
                for (i, x) in v.iter().enumerate() {
                    if i != j && i != kp as usize {
                        e[m] = *x;
                        m += 1;
                    }
                }
                if e[0] > e[1] {
                    e.swap(0, 1);
                }
                s.edges.push((e, id, j as u8));
            }
        }
        // Each key occurs exactly twice: match the pairs through a small open-addressing table
        // (sorting them cost a third of the build time).
        let bits = (2 * s.edges.len())
            .next_power_of_two()
            .trailing_zeros()
            .max(4);
        s.table.clear();
        s.table.resize(1 << bits, (u64::MAX, 0, 0));
        for &(e, a, ja) in &s.edges {
            let key = ((e[0] as u64) << 32) | e[1] as u64;
            let mut h = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize;
            loop {
                let slot = s.table[h];
                if slot.0 == u64::MAX {
                    s.table[h] = (key, a, ja);
                    break;
                }
                if slot.0 == key {
                    let (b, jb) = (slot.1, slot.2);
                    self.cells[a as usize].neighbors[ja as usize] = b;
                    self.cells[b as usize].neighbors[jb as usize] = a;
                    break;
                }
                h = (h + 1) & ((1 << bits) - 1);
            }
        }
        for &c in &s.cavity {
            s.mark[c as usize] = 0;
            self.cells[c as usize].vertices = [NONE; 4];
            s.free.push(c);
        }
        s.new_cells
            .iter()
            .map(|(id, _)| *id)
            .find(|id| !self.cells[*id as usize].is_infinite())
            .unwrap_or(s.new_cells[0].0)
    }

    /// Drops dead cells and renumbers neighbours.
    fn compact(&mut self) {
        let mut remap = vec![NONE; self.cells.len()];
        let mut live = Vec::with_capacity(self.cells.len());
        for (i, c) in self.cells.iter().enumerate() {
            if c.vertices[0] != NONE {
                remap[i] = live.len() as u32;
                live.push(*c);
            }
        }
        for c in &mut live {
            for n in &mut c.neighbors {
                *n = remap[*n as usize];
            }
        }
        self.cells = live;
        // Hull faces: an infinite cell with the infinite vertex at k; putting an outside point
        // at k is positive, so the other three in cyclic order after k face outward when k is
        // odd and inward when even (the parity of the permutation moving k to the front).
        self.hull = self
            .cells
            .iter()
            .enumerate()
            .filter_map(|(i, c)| {
                let k = c.vertices.iter().position(|v| *v == INFINITE)?;
                let f = [1, 2, 3].map(|j| c.vertices[(k + j) % 4]);
                Some((if k % 2 == 1 { f } else { [f[0], f[2], f[1]] }, i as u32))
            })
            .collect();
    }

    /// The finite cells.
    pub fn finite_cells(&self) -> impl Iterator<Item = (u32, &Cell)> {
        self.cells
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.is_infinite())
            .map(|(i, c)| (i as u32, c))
    }
}

#[derive(Default)]
struct Scratch {
    cavity: Vec<u32>,
    boundary: Vec<(u32, u8, u32)>,
    mark: Vec<u8>,
    tested: Vec<u32>,
    stack: Vec<u32>,
    new_cells: Vec<(u32, u8)>,
    edges: Vec<([u32; 2], u32, u8)>,
    table: Vec<(u64, u32, u8)>,
    free: Vec<u32>,
}

/// Morton code of a point quantised to 21 bits per axis inside `[lo, hi]`.
pub(crate) fn morton(p: &P3, lo: &P3, scale: &P3) -> u64 {
    let mut code = 0u64;
    let q: [u64; 3] =
        std::array::from_fn(|a| (((p[a] - lo[a]) * scale[a]).clamp(0.0, 2_097_151.0)) as u64);
    for bit in 0..21 {
        for (a, v) in q.iter().enumerate() {
            code |= ((v >> bit) & 1) << (3 * bit + a);
        }
    }
    code
}

/// Scale factors mapping a box onto the 21-bit Morton grid.
pub(crate) fn morton_frame(points: &[P3]) -> (P3, P3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let scale = std::array::from_fn(|a| {
        let e = hi[a] - lo[a];
        if e > 0.0 { 2_097_151.0 / e } else { 0.0 }
    });
    (lo, scale)
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// BRIO: point i joins round r with probability 2^-(R - r) (from a seeded hash of i), rounds in
/// increasing size, Morton order inside each.
fn insertion_order(points: &[P3], first: [u32; 4], seed: u64) -> Vec<u32> {
    let (lo, scale) = morton_frame(points);
    let mut keyed: Vec<(u32, u64, u32)> = (0..points.len() as u32)
        .filter(|i| !first.contains(i))
        .map(|i| {
            // Geometric: half the points have 0 leading zeros (last round), a quarter 1, ...
            let lz = splitmix(seed ^ splitmix(i as u64)).leading_zeros().min(20);
            (20 - lz, morton(&points[i as usize], &lo, &scale), i)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, _, i)| i).collect()
}

impl Delaunay3 {
    /// Checks every invariant: finite cells strictly positive (exact `orient`); adjacency
    /// face-to-face and symmetric; every hull face a supporting plane of all points (so the
    /// finite cells tile the convex hull); each cell empty of its neighbours' opposite vertices
    /// under the perturbed in-sphere test (locally Delaunay, hence Delaunay); and, when
    /// `global` is set, empty of every point.
    pub fn validate(&self, global: bool) -> Result<(), String> {
        let pts = &self.points;
        let face = |c: &Cell, k: usize| {
            let mut f: Vec<u32> = (0..4).filter(|i| *i != k).map(|i| c.vertices[i]).collect();
            f.sort_unstable();
            f
        };
        for (ci, c) in self.cells.iter().enumerate() {
            if !c.is_infinite() {
                let p = c.vertices.map(|v| &pts[v as usize]);
                if orient(p[0], p[1], p[2], p[3]) <= 0 {
                    return Err(format!(
                        "cell {ci} {:?} is not positively oriented",
                        c.vertices
                    ));
                }
            }
            for k in 0..4 {
                let n = c.neighbors[k] as usize;
                let other = self
                    .cells
                    .get(n)
                    .ok_or(format!("cell {ci} has no neighbour {k}"))?;
                let back = other.neighbors.iter().position(|x| *x as usize == ci);
                let Some(back) = back else {
                    return Err(format!("cell {n} does not point back to cell {ci}"));
                };
                if face(c, k) != face(other, back) {
                    return Err(format!(
                        "cells {ci} and {n} do not share face {:?}",
                        face(c, k)
                    ));
                }
                let opp = other.vertices[back];
                if !c.is_infinite() && opp != INFINITE {
                    let t = c.vertices.map(|v| &pts[v as usize]);
                    if in_sphere(t, c.vertices, &pts[opp as usize], opp) {
                        return Err(format!(
                            "cell {ci} is not Delaunay: vertex {opp} of neighbour {n}"
                        ));
                    }
                }
            }
            if let Some(k) = c.vertices.iter().position(|v| *v == INFINITE) {
                // Replacing the infinite vertex by any point must not give a positive cell.
                for (pi, p) in pts.iter().enumerate() {
                    let mut q = c
                        .vertices
                        .map(|v| if v == INFINITE { p } else { &pts[v as usize] });
                    q[k] = p;
                    if orient(q[0], q[1], q[2], q[3]) > 0 {
                        return Err(format!("hull face of cell {ci} has point {pi} beyond it"));
                    }
                }
                let f = self
                    .hull
                    .iter()
                    .find(|(_, cell)| *cell as usize == ci)
                    .ok_or(format!("cell {ci} is missing from the hull list"))?;
                let fp = f.0.map(|v| &pts[v as usize]);
                if let Some(pi) = pts.iter().position(|p| orient(fp[0], fp[1], fp[2], p) > 0) {
                    return Err(format!(
                        "hull triangle {:?} does not face outward (point {pi})",
                        f.0
                    ));
                }
            } else if global {
                let t = c.vertices.map(|v| &pts[v as usize]);
                for (pi, p) in pts.iter().enumerate() {
                    if !c.vertices.contains(&(pi as u32)) && in_sphere(t, c.vertices, p, pi as u32)
                    {
                        return Err(format!("cell {ci} has point {pi} inside its circumsphere"));
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<P3> {
        let mut v = Vec::new();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    v.push([x as f64, y as f64, z as f64]);
                }
            }
        }
        v
    }

    fn first_four(p: &[P3]) -> [u32; 4] {
        let c = (2..p.len())
            .find(|&i| !super::super::predicates::collinear(&p[0], &p[1], &p[i]))
            .unwrap();
        let d = (c + 1..p.len())
            .find(|&i| orient(&p[0], &p[1], &p[c], &p[i]) != 0)
            .unwrap();
        [0, 1, c as u32, d as u32]
    }

    #[test]
    fn grids_are_valid() {
        for n in [2, 3, 5] {
            let p = grid(n);
            let d = Delaunay3::build(p.clone(), first_four(&p), 1);
            d.validate(true).unwrap();
            // A cube of side n-1 split into tetrahedra: volumes add up.
            let vol: f64 = d
                .finite_cells()
                .map(|(_, c)| {
                    let q = c.vertices.map(|v| glam::DVec3::from_array(p[v as usize]));
                    (q[1] - q[0]).dot((q[2] - q[0]).cross(q[3] - q[0])) / 6.0
                })
                .sum();
            assert!(
                (vol - ((n - 1) as f64).powi(3)).abs() < 1e-9,
                "n {n}: volume {vol}"
            );
        }
    }

    #[test]
    fn random_points_are_valid() {
        let mut s = 1u64;
        let mut r = || {
            s = splitmix(s);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let p: Vec<P3> = (0..300).map(|_| [r(), r(), r()]).collect();
        let d = Delaunay3::build(p.clone(), first_four(&p), 7);
        d.validate(true).unwrap();
    }
}
