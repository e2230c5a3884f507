//! Varied, seeded levels for training and testing the scorer: single rooms, multi-room flats with
//! doors, corridors with side rooms, atria with pillars and skylights, and open courtyards.
//! Sizes run from 2 m to 60 m; walls are solid slabs of varied thickness (so candidates inside
//! them are classified as such), with doors and windows cut out of them; ceilings vary in height.
//! Light is a mix of a sun (`KHR_lights_punctual` directional) through windows, skylights or an
//! open roof, a constant sky (returned beside the glTF: the baker takes it as `Sky::Constant`),
//! coloured point and spot lights, and emissive ceiling panels, each scaled bright or dim. A
//! share of the open levels ([`NIGHT_SHARE`]) is at night: no sun, a black sky, lamps inside.
//! Furniture-like boxes and cylinders stand on the floors.
//!
//! Every level is a pure function of its seed ([`level`]); [`GENERATOR_VERSION`] names the
//! generator in dataset manifests and changes whenever the output of a seed does.

use crate::Gltf;
use crate::levels::MeshData;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde_json::json;

/// Changes whenever a seed's level changes.
pub const GENERATOR_VERSION: &str = "lpnn-procedural-2";

/// The kinds of level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Room,
    Flat,
    Corridor,
    Atrium,
    Courtyard,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Room => "room",
            Kind::Flat => "flat",
            Kind::Corridor => "corridor",
            Kind::Atrium => "atrium",
            Kind::Courtyard => "courtyard",
        }
    }
}

/// A generated level.
pub struct Level {
    pub gltf: Gltf,
    pub kind: Kind,
    /// Constant sky radiance for rays that leave the level (zero for closed levels).
    pub sky: [f32; 3],
    /// Size of the bounding box, metres.
    pub size: Vec3,
    /// Lights by kind: (sun, point, spot, emissive panels).
    pub lights: (u32, u32, u32, u32),
    /// Whether light from outside can enter (windows, skylights, open roof or sides).
    pub open: bool,
    /// An open level at night: no sun and a black sky, lit from inside only, its openings
    /// letting light out (as the open front of a Cornell box does).
    pub night: bool,
}

/// An opening in a wall: `[u0, u1] x [v0, v1]` along the wall and up from its foot, metres.
type Opening = [f32; 4];

/// Builder state of one level.
struct Builder {
    rng: Pcg64Mcg,
    shell: MeshData,
    props: MeshData,
    panels: MeshData,
    gltf: Gltf,
    lights: (u32, u32, u32, u32),
    /// Global brightness scale (dim to bright levels).
    exposure: f32,
    /// Drawn for every level; it applies to open ones only (see [`Level::night`]).
    night: bool,
}

impl Builder {
    fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.rng.random::<f32>()
    }

    fn chance(&mut self, p: f32) -> bool {
        self.rng.random::<f32>() < p
    }

    fn colour(&mut self, lo: f32, hi: f32) -> [f32; 3] {
        let base = self.range(lo, hi);
        let tint = [
            self.range(0.8, 1.2),
            self.range(0.8, 1.2),
            self.range(0.8, 1.2),
        ];
        tint.map(|t| (base * t).clamp(0.02, 0.95))
    }

    fn light_colour(&mut self) -> [f32; 3] {
        match self.rng.random_range(0..4) {
            0 => [1.0, 0.85, 0.6],
            1 => [0.8, 0.9, 1.0],
            2 => [1.0, 1.0, 1.0],
            _ => [
                self.range(0.4, 1.0),
                self.range(0.4, 1.0),
                self.range(0.4, 1.0),
            ],
        }
    }

    /// A wall along `axis` (0 = x, 2 = z) from `a` to `b`, centred at `at` on the other
    /// horizontal axis, `thickness` thick, from `y0` up `height`, with `openings` cut out: one
    /// closed slab per solid piece.
    #[allow(clippy::too_many_arguments)]
    fn wall(
        &mut self,
        axis: usize,
        a: f32,
        b: f32,
        at: f32,
        thickness: f32,
        y0: f32,
        height: f32,
        openings: &[Opening],
    ) {
        let mut cuts = vec![a, b];
        for o in openings {
            cuts.push(o[0].clamp(a, b));
            cuts.push(o[1].clamp(a, b));
        }
        cuts.sort_by(f32::total_cmp);
        cuts.dedup();
        for w in cuts.windows(2) {
            let (u0, u1) = (w[0], w[1]);
            if u1 - u0 < 1e-3 {
                continue;
            }
            let mid = 0.5 * (u0 + u1);
            let mut spans = vec![0.0, height];
            for o in openings.iter().filter(|o| o[0] < mid && mid < o[1]) {
                spans.push(o[2].clamp(0.0, height));
                spans.push(o[3].clamp(0.0, height));
            }
            spans.sort_by(f32::total_cmp);
            // Solid pieces alternate with openings, starting solid at the foot.
            for v in spans.windows(2) {
                let inside_opening = openings.iter().any(|o| {
                    o[0] < mid
                        && mid < o[1]
                        && o[2] < 0.5 * (v[0] + v[1])
                        && 0.5 * (v[0] + v[1]) < o[3]
                });
                if inside_opening || v[1] - v[0] < 1e-3 {
                    continue;
                }
                let (lo, hi) = if axis == 0 {
                    (
                        Vec3::new(u0, y0 + v[0], at - thickness / 2.0),
                        Vec3::new(u1, y0 + v[1], at + thickness / 2.0),
                    )
                } else {
                    (
                        Vec3::new(at - thickness / 2.0, y0 + v[0], u0),
                        Vec3::new(at + thickness / 2.0, y0 + v[1], u1),
                    )
                };
                let n = ((u1 - u0).max(v[1] - v[0]) / 2.0).ceil().clamp(1.0, 16.0) as u32;
                self.shell.cuboid(lo, hi, false, n);
            }
        }
    }

    /// A horizontal slab over `[x0, x1] x [z0, z1]` from `y` to `y + t`, with rectangular holes
    /// (`[x0, x1, z0, z1]`).
    #[allow(clippy::too_many_arguments)]
    fn slab(&mut self, x0: f32, x1: f32, z0: f32, z1: f32, y: f32, t: f32, holes: &[Opening]) {
        // A slab is a wall lying down: u along x, v along z.
        let mut cuts = vec![x0, x1];
        for h in holes {
            cuts.push(h[0].clamp(x0, x1));
            cuts.push(h[1].clamp(x0, x1));
        }
        cuts.sort_by(f32::total_cmp);
        cuts.dedup();
        for w in cuts.windows(2) {
            let (u0, u1) = (w[0], w[1]);
            if u1 - u0 < 1e-3 {
                continue;
            }
            let mid = 0.5 * (u0 + u1);
            let mut spans = vec![z0, z1];
            for h in holes.iter().filter(|h| h[0] < mid && mid < h[1]) {
                spans.push(h[2].clamp(z0, z1));
                spans.push(h[3].clamp(z0, z1));
            }
            spans.sort_by(f32::total_cmp);
            for v in spans.windows(2) {
                let vm = 0.5 * (v[0] + v[1]);
                let in_hole = holes
                    .iter()
                    .any(|h| h[0] < mid && mid < h[1] && h[2] < vm && vm < h[3]);
                if in_hole || v[1] - v[0] < 1e-3 {
                    continue;
                }
                let n = ((u1 - u0).max(v[1] - v[0]) / 2.0).ceil().clamp(1.0, 16.0) as u32;
                self.shell
                    .cuboid(Vec3::new(u0, y, v[0]), Vec3::new(u1, y + t, v[1]), false, n);
            }
        }
    }

    /// Boxes and cylinders standing on the floor of `[x0, x1] x [z0, z1]`.
    fn furnish(&mut self, x0: f32, x1: f32, z0: f32, z1: f32, ceiling: f32, count: u32) {
        for _ in 0..count {
            let (w, d) = (self.range(0.3, 1.6), self.range(0.3, 1.6));
            if x1 - x0 < w + 0.4 || z1 - z0 < d + 0.4 {
                continue;
            }
            let h = self.range(0.3, (ceiling * 0.6).max(0.4));
            let x = self.range(x0 + 0.2, x1 - w - 0.2);
            let z = self.range(z0 + 0.2, z1 - d - 0.2);
            if self.chance(0.7) {
                self.props
                    .cuboid(Vec3::new(x, 0.0, z), Vec3::new(x + w, h, z + d), false, 2);
            } else {
                let r = 0.5 * w.min(d);
                self.props
                    .cylinder(Vec3::new(x + r, 0.0, z + r), r, h, 12, 2);
            }
        }
    }

    fn point_light(&mut self, p: Vec3, span: f32) {
        let c = self.light_colour();
        // Candela scaled with the room so that dim and bright levels both occur.
        let intensity = self.exposure * self.range(20.0, 150.0) * span.max(2.0).powi(2) / 16.0;
        self.gltf.light(
            json!({"type": "point", "color": c, "intensity": intensity}),
            json!({"translation": [p.x, p.y, p.z]}),
        );
        self.lights.1 += 1;
    }

    fn spot_light(&mut self, p: Vec3, span: f32) {
        let c = self.light_colour();
        let intensity = self.exposure * self.range(100.0, 600.0) * span.max(2.0).powi(2) / 16.0;
        let outer = self.range(0.4, 0.9);
        let inner = outer * self.range(0.3, 0.9);
        // Pointing down, tilted a little: -Z of the node turned about X by -90 degrees +- 0.3.
        let a = -std::f32::consts::FRAC_PI_2 + self.range(-0.3, 0.3);
        let (s, co) = (0.5 * a).sin_cos();
        self.gltf.light(
            json!({"type": "spot", "color": c, "intensity": intensity,
                   "spot": {"innerConeAngle": inner, "outerConeAngle": outer}}),
            json!({"translation": [p.x, p.y, p.z], "rotation": [s, 0.0, 0.0, co]}),
        );
        self.lights.2 += 1;
    }

    /// An emissive panel just under the ceiling at height `y`.
    fn panel(&mut self, x: f32, z: f32, y: f32) {
        let (w, d) = (self.range(0.4, 1.5), self.range(0.4, 1.5));
        // Facing down: u x v = -y.
        self.panels.quad(
            Vec3::new(x - w / 2.0, y, z - d / 2.0),
            Vec3::new(w, 0.0, 0.0),
            Vec3::new(0.0, 0.0, d),
            1,
            1,
        );
        self.lights.3 += 1;
    }

    /// The sun, by day; nothing at night.
    fn sun(&mut self) {
        if self.night {
            return;
        }
        // Elevation 20 to 70 degrees, any azimuth; -Z of the node is the light's direction.
        let elev = self.range(0.35, 1.2);
        let azim = self.range(0.0, std::f32::consts::TAU);
        let dir = Vec3::new(
            elev.cos() * azim.cos(),
            -elev.sin(),
            elev.cos() * azim.sin(),
        );
        let q = glam::Quat::from_rotation_arc(Vec3::NEG_Z, dir.normalize());
        let lux = self.exposure * self.range(2000.0, 30000.0) / 10.0;
        self.gltf.light(
            json!({"type": "directional", "color": [1.0, 0.95, 0.85], "intensity": lux}),
            json!({"rotation": [q.x, q.y, q.z, q.w]}),
        );
        self.lights.0 += 1;
    }
}

/// Candidates a level's lattice aims at, at most (the teacher runs to 4 probes on each).
pub const MAX_CELLS: f64 = 2400.0;

/// The share of open levels generated at night (lpnn-procedural-2): openings to a black
/// outside, lit from inside only. Version 1 had none, and the shared scenes' Cornell boxes (an
/// open side, an emissive ceiling quad, no sky) were the scorer's worst.
pub const NIGHT_SHARE: f64 = 0.35;

/// The lattice spacing (metres) the dataset uses for a level of bounding-box extent `ext` and
/// seed `seed`: 10 to 20 cells along the longest axis and at least 3 across the shortest,
/// coarser where that would exceed [`MAX_CELLS`].
pub fn lattice_spacing(ext: glam::DVec3, seed: u64) -> f32 {
    let res = 10.0 + (seed % 11) as f64;
    (ext.max_element() / res)
        .min(ext.min_element() / 3.0)
        .max((ext.x * ext.y * ext.z / MAX_CELLS).cbrt()) as f32
}

/// The level of `seed`.
pub fn level(seed: u64) -> Level {
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x5EED_1E7E_1000_0001);
    let kind = match rng.random_range(0..10) {
        0..=2 => Kind::Room,
        3..=4 => Kind::Flat,
        5..=6 => Kind::Corridor,
        7..=8 => Kind::Atrium,
        _ => Kind::Courtyard,
    };
    let exposure = 10f32.powf(rng.random_range(-1.0..1.0));
    // Night is drawn from a stream of its own, so that every level it leaves by day is the
    // same as in lpnn-procedural-1, draw for draw.
    let night = Pcg64Mcg::seed_from_u64(seed ^ 0x5EED_1E7E_2000_0002).random_bool(NIGHT_SHARE);
    let mut b = Builder {
        rng,
        shell: MeshData::default(),
        props: MeshData::default(),
        panels: MeshData::default(),
        gltf: Gltf::new(),
        lights: (0, 0, 0, 0),
        exposure,
        night,
    };
    let t = b.range(0.1, 0.4);
    let (w, d, h, open) = match kind {
        Kind::Room => room(&mut b, t),
        Kind::Flat => flat(&mut b, t),
        Kind::Corridor => corridor(&mut b, t),
        Kind::Atrium => atrium(&mut b, t),
        Kind::Courtyard => courtyard(&mut b, t),
    };
    // Every level has some light inside: a lamp if nothing else lit it.
    if b.lights == (0, 0, 0, 0) {
        b.point_light(Vec3::new(w / 2.0, h * 0.7, d / 2.0), w.max(d));
    }
    let night = open && b.night;
    let sky = if open && !night {
        let s = exposure * b.range(0.2, 3.0);
        let tint = b.light_colour();
        tint.map(|c| c * s)
    } else {
        [0.0; 3]
    };
    let wall = b.colour(0.3, 0.85);
    let prop = b.colour(0.1, 0.7);
    let emit = b.light_colour();
    let strength = exposure * b.range(2.0, 20.0);
    let Builder {
        shell,
        props,
        panels,
        mut gltf,
        lights,
        ..
    } = b;
    let m_wall = gltf.material(wall, [0.0; 3], None, false);
    shell.add_to(&mut gltf, m_wall);
    if props.triangles() > 0 {
        let m_prop = gltf.material(prop, [0.0; 3], None, false);
        props.add_to(&mut gltf, m_prop);
    }
    if panels.triangles() > 0 {
        let m_panel = gltf.material([0.8; 3], emit, Some(strength), false);
        panels.add_to(&mut gltf, m_panel);
    }
    Level {
        gltf,
        kind,
        sky,
        size: Vec3::new(w, h, d),
        lights,
        open,
        night,
    }
}

/// Lights the interior box `[x0, x1] x [0, h] x [z0, z1]` with one or two of the interior kinds.
fn interior_lights(b: &mut Builder, x0: f32, x1: f32, z0: f32, z1: f32, h: f32) {
    let span = (x1 - x0).max(z1 - z0);
    let n = 1 + (b.rng.random::<f32>() * 2.0) as u32;
    for _ in 0..n {
        let x = b.range(x0 + 0.2 * (x1 - x0), x1 - 0.2 * (x1 - x0));
        let z = b.range(z0 + 0.2 * (z1 - z0), z1 - 0.2 * (z1 - z0));
        match b.rng.random_range(0..3) {
            0 => {
                let y = h * b.range(0.5, 0.9);
                b.point_light(Vec3::new(x, y, z), span)
            }
            1 => b.spot_light(Vec3::new(x, h * 0.95, z), span),
            _ => b.panel(x, z, h - 0.01),
        }
    }
}

/// Windows along a wall of length `len`: openings at sill height.
fn windows(b: &mut Builder, len: f32, h: f32) -> Vec<Opening> {
    let n = (len / 3.0).floor().max(1.0) as u32;
    let mut out = Vec::new();
    for i in 0..n {
        if b.chance(0.6) {
            let c = (i as f32 + 0.5) * len / n as f32;
            let ww = b.range(0.5, (len / n as f32 * 0.7).max(0.6));
            out.push([c - ww / 2.0, c + ww / 2.0, h * 0.3, h * b.range(0.6, 0.9)]);
        }
    }
    out
}

/// One closed or windowed room, 2 to 12 m.
fn room(b: &mut Builder, t: f32) -> (f32, f32, f32, bool) {
    let (w, d) = (b.range(2.0, 12.0), b.range(2.0, 12.0));
    let h = b.range(2.2, 4.5);
    let open = b.chance(0.5);
    let win = if open { windows(b, w, h) } else { Vec::new() };
    let open = !win.is_empty();
    b.slab(0.0, w, 0.0, d, -t, t, &[]);
    b.slab(0.0, w, 0.0, d, h, t, &[]);
    b.wall(0, -t, w + t, -t / 2.0, t, -t, h + 2.0 * t, &[]);
    let win_shifted: Vec<Opening> = win
        .iter()
        .map(|o| [o[0], o[1], o[2] + t, o[3] + t])
        .collect();
    b.wall(0, -t, w + t, d + t / 2.0, t, -t, h + 2.0 * t, &win_shifted);
    b.wall(2, 0.0, d, -t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(2, 0.0, d, w + t / 2.0, t, -t, h + 2.0 * t, &[]);
    if open {
        b.sun();
    }
    if !open || b.night || b.chance(0.5) {
        interior_lights(b, 0.0, w, 0.0, d, h);
    }
    let n = b.rng.random_range(0..6);
    b.furnish(0.0, w, 0.0, d, h, n);
    (w, d, h, open)
}

/// A flat: a grid of rooms with doors in the inner walls, windows in some outer walls.
fn flat(b: &mut Builder, t: f32) -> (f32, f32, f32, bool) {
    let (nx, nz) = (b.rng.random_range(2..4), b.rng.random_range(1..3));
    let (cw, cd) = (b.range(3.0, 7.0), b.range(3.0, 7.0));
    let (w, d) = (nx as f32 * cw, nz as f32 * cd);
    let h = b.range(2.4, 3.2);
    b.slab(0.0, w, 0.0, d, -t, t, &[]);
    b.slab(0.0, w, 0.0, d, h, t, &[]);
    let win = if b.chance(0.6) {
        windows(b, w, h)
    } else {
        Vec::new()
    };
    let open = !win.is_empty();
    let win_shifted: Vec<Opening> = win
        .iter()
        .map(|o| [o[0], o[1], o[2] + t, o[3] + t])
        .collect();
    b.wall(0, -t, w + t, -t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(0, -t, w + t, d + t / 2.0, t, -t, h + 2.0 * t, &win_shifted);
    b.wall(2, 0.0, d, -t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(2, 0.0, d, w + t / 2.0, t, -t, h + 2.0 * t, &[]);
    // Inner walls with one door per room edge.
    let door = |b: &mut Builder, len: f32| -> Opening {
        let dw = b.range(0.8, 1.2);
        let c = b.range(dw, len - dw);
        [c - dw / 2.0, c + dw / 2.0, 0.0, 2.1f32.min(h - 0.1)]
    };
    for i in 1..nx {
        let x = i as f32 * cw;
        for k in 0..nz {
            let o = door(b, cd);
            let z0 = k as f32 * cd;
            b.wall(
                2,
                z0,
                z0 + cd,
                x,
                t,
                0.0,
                h,
                &[[z0 + o[0], z0 + o[1], o[2], o[3]]],
            );
        }
    }
    for k in 1..nz {
        let z = k as f32 * cd;
        for i in 0..nx {
            let o = door(b, cw);
            let x0 = i as f32 * cw;
            b.wall(
                0,
                x0,
                x0 + cw,
                z,
                t,
                0.0,
                h,
                &[[x0 + o[0], x0 + o[1], o[2], o[3]]],
            );
        }
    }
    if open {
        b.sun();
    }
    for i in 0..nx {
        for k in 0..nz {
            let (x0, z0) = (i as f32 * cw, k as f32 * cd);
            if b.chance(0.6) {
                interior_lights(b, x0, x0 + cw, z0, z0 + cd, h);
            }
            let n = b.rng.random_range(0..4);
            b.furnish(x0 + t, x0 + cw - t, z0 + t, z0 + cd - t, h, n);
        }
    }
    (w, d, h, open)
}

/// A corridor along x, 15 to 60 m, with side rooms through doors on one or both sides.
fn corridor(b: &mut Builder, t: f32) -> (f32, f32, f32, bool) {
    let len = b.range(15.0, 60.0);
    let cw = b.range(1.8, 4.0);
    let rd = b.range(3.0, 6.0);
    let h = b.range(2.4, 3.5);
    let both = b.chance(0.5);
    let d = cw + rd * if both { 2.0 } else { 1.0 };
    let z_c0 = if both { rd } else { 0.0 };
    b.slab(0.0, len, 0.0, d, -t, t, &[]);
    b.slab(0.0, len, 0.0, d, h, t, &[]);
    // Outer walls; the far ends may open to the outside.
    let open = b.chance(0.4);
    let end: Vec<Opening> = if open {
        vec![[z_c0, z_c0 + cw, 0.0 + t, h + t]]
    } else {
        Vec::new()
    };
    b.wall(0, -t, len + t, -t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(0, -t, len + t, d + t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(2, 0.0, d, -t / 2.0, t, -t, h + 2.0 * t, &end);
    b.wall(2, 0.0, d, len + t / 2.0, t, -t, h + 2.0 * t, &[]);
    let rooms = (len / b.range(4.0, 8.0)).floor().max(1.0) as u32;
    let rw = len / rooms as f32;
    for side in 0..if both { 2 } else { 1 } {
        let (zw, z0, z1) = if side == 0 {
            (z_c0 + cw, z_c0 + cw, d)
        } else {
            (z_c0, 0.0, z_c0)
        };
        let mut doors = Vec::new();
        for r in 0..rooms {
            let x0 = r as f32 * rw;
            if r > 0 {
                b.wall(2, z0, z1, x0, t, 0.0, h, &[]);
            }
            if b.chance(0.8) {
                let c = x0 + b.range(1.0, rw - 1.0);
                doors.push([c - 0.45, c + 0.45, 0.0, 2.1f32.min(h - 0.1)]);
            }
            if b.chance(0.5) {
                interior_lights(b, x0, x0 + rw, z0, z1, h);
            }
            let n = b.rng.random_range(0..3);
            b.furnish(x0 + t, x0 + rw - t, z0 + t, z1 - t, h, n);
        }
        b.wall(0, 0.0, len, zw, t, 0.0, h, &doors);
    }
    // Corridor lamps every few metres.
    let lamps = (len / b.range(5.0, 12.0)).ceil() as u32;
    for i in 0..lamps {
        let x = (i as f32 + 0.5) * len / lamps as f32;
        if b.chance(0.7) {
            b.panel(x, z_c0 + cw / 2.0, h - 0.01);
        } else {
            b.point_light(Vec3::new(x, h * 0.8, z_c0 + cw / 2.0), cw * 2.0);
        }
    }
    if open {
        b.sun();
    }
    (len, d, h, open)
}

/// A hall of 20 to 60 m with pillars, an optional balcony and skylights.
fn atrium(b: &mut Builder, t: f32) -> (f32, f32, f32, bool) {
    let (w, d) = (b.range(20.0, 60.0), b.range(15.0, 45.0));
    let h = b.range(6.0, 16.0);
    let sky_holes = if b.chance(0.6) {
        let n = b.rng.random_range(1..4);
        (0..n)
            .map(|i| {
                let c = (i as f32 + 0.5) * w / n as f32;
                let (hw, hd) = (b.range(1.5, 4.0), b.range(2.0, d * 0.3));
                [c - hw, c + hw, d / 2.0 - hd, d / 2.0 + hd]
            })
            .collect()
    } else {
        Vec::new()
    };
    let win = if b.chance(0.4) {
        windows(b, w, h)
    } else {
        Vec::new()
    };
    let open = !sky_holes.is_empty() || !win.is_empty();
    b.slab(0.0, w, 0.0, d, -t, t, &[]);
    b.slab(0.0, w, 0.0, d, h, t, &sky_holes);
    let win_shifted: Vec<Opening> = win
        .iter()
        .map(|o| [o[0], o[1], o[2] + t, o[3] + t])
        .collect();
    b.wall(0, -t, w + t, -t / 2.0, t, -t, h + 2.0 * t, &win_shifted);
    b.wall(0, -t, w + t, d + t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(2, 0.0, d, -t / 2.0, t, -t, h + 2.0 * t, &[]);
    b.wall(2, 0.0, d, w + t / 2.0, t, -t, h + 2.0 * t, &[]);
    let (px, pz) = (b.rng.random_range(2..7), b.rng.random_range(2..5));
    let r = b.range(0.3, 1.0);
    let square = b.chance(0.5);
    for i in 0..px {
        for k in 0..pz {
            let x = w * (i as f32 + 0.5) / px as f32;
            let z = d * (k as f32 + 0.5) / pz as f32;
            if square {
                b.shell.cuboid(
                    Vec3::new(x - r, 0.0, z - r),
                    Vec3::new(x + r, h, z + r),
                    false,
                    4,
                );
            } else {
                b.shell.cylinder(Vec3::new(x, 0.0, z), r, h, 16, 4);
            }
        }
    }
    if b.chance(0.5) {
        let y = h * b.range(0.35, 0.5);
        let bd = b.range(2.0, 5.0);
        b.slab(0.0, w, 0.0, bd, y, 0.3, &[]);
        if b.chance(0.7) {
            interior_lights(b, 0.0, w, 0.0, bd, y);
        }
    }
    if open {
        b.sun();
    }
    if !open || b.night || b.chance(0.6) {
        interior_lights(b, 0.0, w, 0.0, d, h);
    }
    let n = b.rng.random_range(3..20);
    b.furnish(0.0, w, 0.0, d, h, n);
    (w, d, h, open)
}

/// An open courtyard: a floor, low and high walls around, no roof, lit by sun and sky.
fn courtyard(b: &mut Builder, t: f32) -> (f32, f32, f32, bool) {
    let (w, d) = (b.range(8.0, 40.0), b.range(8.0, 40.0));
    let h = b.range(2.0, 10.0);
    b.slab(-t, w + t, -t, d + t, -t, t, &[]);
    let gate = b.range(1.0, 3.0);
    b.wall(
        0,
        -t,
        w + t,
        -t / 2.0,
        t,
        0.0,
        h,
        &[[w / 2.0 - gate, w / 2.0 + gate, 0.0, h * 0.8]],
    );
    let h2 = h * b.range(0.3, 1.0);
    b.wall(0, -t, w + t, d + t / 2.0, t, 0.0, h2, &[]);
    b.wall(2, 0.0, d, -t / 2.0, t, 0.0, h, &[]);
    b.wall(2, 0.0, d, w + t / 2.0, t, 0.0, h2, &[]);
    b.sun();
    if b.night || b.chance(0.4) {
        interior_lights(b, 0.0, w, 0.0, d, h);
    }
    let n = b.rng.random_range(2..12);
    b.furnish(0.0, w, 0.0, d, h, n);
    (w, d, h, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Night levels are open, sunless, under a black sky and lit from inside; about
    /// [`NIGHT_SHARE`] of the open levels are drawn at night, and no closed level is.
    #[test]
    fn night_levels_are_lit_from_inside_only() {
        let (mut open, mut night) = (0, 0);
        for seed in 0..160 {
            let l = level(seed);
            open += usize::from(l.open);
            if !l.night {
                continue;
            }
            night += 1;
            assert!(l.open, "seed {seed}: a closed level at night");
            assert_eq!(l.lights.0, 0, "seed {seed}: a sun at night");
            assert_eq!(l.sky, [0.0; 3], "seed {seed}: a sky at night");
            let (_, point, spot, panels) = l.lights;
            assert!(point + spot + panels > 0, "seed {seed}: no lamp at night");
        }
        let share = night as f64 / open as f64;
        assert!(
            (0.2..0.5).contains(&share),
            "{night} of {open} open levels at night"
        );
    }
}
