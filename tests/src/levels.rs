//! Generated levels. Sizes are metres; every generator is deterministic.

use crate::Gltf;
use glam::Vec3;
use serde_json::json;

/// Triangles under construction (one material).
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    pub positions: Vec<[f32; 3]>,
    pub indices: Vec<u32>,
}

impl MeshData {
    /// Triangles in the mesh.
    pub fn triangles(&self) -> usize {
        self.indices.len() / 3
    }

    /// A parallelogram `o + s u + t v`, s, t in [0, 1], cut into `nu` x `nv` cells (two
    /// triangles each), facing `u × v`.
    pub fn quad(&mut self, o: Vec3, u: Vec3, v: Vec3, nu: u32, nv: u32) {
        let (nu, nv) = (nu.max(1), nv.max(1));
        let base = self.positions.len() as u32;
        for j in 0..=nv {
            for i in 0..=nu {
                let p = o + u * (i as f32 / nu as f32) + v * (j as f32 / nv as f32);
                self.positions.push(p.to_array());
            }
        }
        let row = nu + 1;
        for j in 0..nv {
            for i in 0..nu {
                let a = base + j * row + i;
                let (b, c, d) = (a + 1, a + row, a + row + 1);
                self.indices.extend_from_slice(&[a, b, d, a, d, c]);
            }
        }
    }

    /// The six faces of the box `[min, max]`, facing out (or in, for a room), each cut `n` x `n`.
    pub fn cuboid(&mut self, min: Vec3, max: Vec3, inward: bool, n: u32) {
        let e = max - min;
        let (x, y, z) = (Vec3::X * e.x, Vec3::Y * e.y, Vec3::Z * e.z);
        // (origin, u, v) with u × v pointing out of the box.
        let faces = [
            (min, z, y),     // -x
            (min + x, y, z), // +x
            (min, x, z),     // -y
            (min + y, z, x), // +y
            (min, y, x),     // -z
            (min + z, x, y), // +z
        ];
        for (o, u, v) in faces {
            if inward {
                self.quad(o, v, u, n, n);
            } else {
                self.quad(o, u, v, n, n);
            }
        }
    }

    /// A closed cylinder standing on `base`, facing out, with `segments` around and `rings` up.
    pub fn cylinder(&mut self, base: Vec3, radius: f32, height: f32, segments: u32, rings: u32) {
        let segments = segments.max(3);
        let rings = rings.max(1);
        let start = self.positions.len() as u32;
        for j in 0..=rings {
            for i in 0..segments {
                let a = std::f32::consts::TAU * i as f32 / segments as f32;
                let p = base
                    + Vec3::new(
                        radius * a.cos(),
                        height * j as f32 / rings as f32,
                        radius * a.sin(),
                    );
                self.positions.push(p.to_array());
            }
        }
        for j in 0..rings {
            for i in 0..segments {
                let a = start + j * segments + i;
                let b = start + j * segments + (i + 1) % segments;
                let (c, d) = (a + segments, b + segments);
                self.indices.extend_from_slice(&[a, c, d, a, d, b]);
            }
        }
        // Caps as fans around a centre vertex.
        for (y, up) in [(0.0, false), (height, true)] {
            let centre = self.positions.len() as u32;
            self.positions.push((base + Vec3::Y * y).to_array());
            let ring = start + if up { rings * segments } else { 0 };
            for i in 0..segments {
                let (a, b) = (ring + i, ring + (i + 1) % segments);
                if up {
                    self.indices.extend_from_slice(&[centre, b, a]);
                } else {
                    self.indices.extend_from_slice(&[centre, a, b]);
                }
            }
        }
    }

    /// Adds the mesh to `g` on a root node with `material`.
    pub fn add_to(&self, g: &mut Gltf, material: usize) -> usize {
        let m = g.mesh(&self.positions, Some(&self.indices), Some(material), 4);
        g.instance(m)
    }
}

/// A closed box room of half-size `half` centred at the origin, faces inward, one material:
/// the white furnace when it emits.
pub fn furnace(half: Vec3, albedo: f32, emission: f32) -> Gltf {
    let mut g = Gltf::new();
    let m = g.material([albedo; 3], [1.0; 3], Some(emission), true);
    let mut mesh = MeshData::default();
    mesh.cuboid(-half, half, true, 2);
    mesh.add_to(&mut g, m);
    g
}

/// An atrium: a closed 40 x 12 x 30 m hall (walls tessellated at about 1 m) with a 6 x 4 grid
/// of pillars, a balcony along the -z wall with a balustrade of 160 balusters, crates scattered
/// on the floor, two warm point lights under the balcony and a spot light from the ceiling.
/// Past the fixed part (about 45k triangles), `min_triangles` is spent half on the pillars'
/// tessellation and half on the number of crates, as detail is spent in real levels.
pub fn atrium(min_triangles: usize) -> Gltf {
    let (w, h, d) = (40.0f32, 12.0f32, 30.0f32);
    let mut g = Gltf::new();
    let wall = g.material([0.75, 0.72, 0.68], [0.0; 3], None, false);
    let stone = g.material([0.55, 0.5, 0.45], [0.0; 3], None, false);
    let red = g.material([0.7, 0.15, 0.1], [0.0; 3], None, false);
    let wood = g.material([0.45, 0.3, 0.15], [0.0; 3], None, false);

    let mut shell = MeshData::default();
    shell.cuboid(
        Vec3::new(-w / 2.0, 0.0, -d / 2.0),
        Vec3::new(w / 2.0, h, d / 2.0),
        true,
        40,
    );
    shell.add_to(&mut g, wall);

    let mut balcony = MeshData::default();
    let z0 = -d / 2.0;
    balcony.cuboid(
        Vec3::new(-w / 2.0 + 0.01, 5.0, z0 + 0.01),
        Vec3::new(w / 2.0 - 0.01, 5.3, z0 + 4.0),
        false,
        20,
    );
    balcony.cuboid(
        Vec3::new(-w / 2.0 + 0.01, 6.3, z0 + 3.9),
        Vec3::new(w / 2.0 - 0.01, 6.4, z0 + 4.0),
        false,
        10,
    );
    for i in 0..160 {
        let x = -w / 2.0 + 0.125 + i as f32 * 0.25;
        balcony.cylinder(Vec3::new(x, 5.3, z0 + 3.95), 0.03, 1.0, 12, 4);
    }
    balcony.add_to(&mut g, red);

    let fixed = shell.triangles() + balcony.triangles();
    let rest = min_triangles.saturating_sub(fixed);
    // Pillars: 24 x (2 s r + 2 s) triangles with r = s / 2.
    let s = (((rest / 2) as f32 / 24.0).sqrt().ceil() as u32).max(8);
    let mut columns = MeshData::default();
    for i in 0..6 {
        for k in 0..4 {
            let x = -w / 2.0 + w * (i as f32 + 0.5) / 6.0;
            let z = -d / 2.0 + d * (k as f32 + 0.5) / 4.0;
            columns.cylinder(Vec3::new(x, 0.0, z), 0.6, h, s, s / 2);
        }
    }
    columns.add_to(&mut g, stone);

    // Crates of 192 triangles, at hashed positions and sizes.
    let crates = rest.saturating_sub(columns.triangles()).div_ceil(192);
    let mut props = MeshData::default();
    let hash = |i: u64, k: u64| {
        let mut z = i.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 31)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z >> 40) as f32 / (1u64 << 24) as f32
    };
    for c in 0..crates as u64 {
        let size = 0.3 + 0.7 * hash(c, 3);
        let x = -w / 2.0 + size + (w - 2.0 * size) * hash(c, 1);
        let z = -d / 2.0 + 4.5 + (d - 4.5 - 2.0 * size) * hash(c, 2);
        props.cuboid(
            Vec3::new(x, 0.0, z),
            Vec3::new(x + size, size, z + size),
            false,
            4,
        );
    }
    if props.triangles() > 0 {
        props.add_to(&mut g, wood);
    }

    g.light(
        json!({"type": "point", "color": [1.0, 0.85, 0.6], "intensity": 4000.0, "range": 30.0}),
        json!({"translation": [-10.0, 4.0, -12.0]}),
    );
    g.light(
        json!({"type": "point", "color": [1.0, 0.85, 0.6], "intensity": 4000.0, "range": 30.0}),
        json!({"translation": [10.0, 4.0, -12.0]}),
    );
    g.light(
        json!({"type": "spot", "color": [0.8, 0.9, 1.0], "intensity": 20000.0,
               "spot": {"innerConeAngle": 0.3, "outerConeAngle": 0.6}}),
        // Pointing down: -Z of the node rotated -90 degrees about X.
        json!({"translation": [0.0, 11.5, 5.0], "rotation": [-std::f32::consts::FRAC_1_SQRT_2, 0.0, 0.0, std::f32::consts::FRAC_1_SQRT_2]}),
    );
    g
}

/// A corridor level: `rooms` closed 8 x 3 x 8 m rooms in a row along +x with a closed 2 m wide
/// corridor box between neighbours (the walls are not cut open: each room is lit by its own
/// point light), every face cut `n` x `n`.
pub fn corridors(rooms: u32, n: u32) -> Gltf {
    let mut g = Gltf::new();
    let wall = g.material([0.7, 0.7, 0.7], [0.0; 3], None, true);
    let mut mesh = MeshData::default();
    let size = 8.0;
    let gap = 4.0;
    for r in 0..rooms.max(1) {
        let x0 = r as f32 * (size + gap);
        mesh.cuboid(
            Vec3::new(x0, 0.0, 0.0),
            Vec3::new(x0 + size, 3.0, size),
            true,
            n,
        );
        if r + 1 < rooms {
            mesh.cuboid(
                Vec3::new(x0 + size, 0.0, size / 2.0 - 1.0),
                Vec3::new(x0 + size + gap, 2.5, size / 2.0 + 1.0),
                true,
                n,
            );
        }
        g.light(
            json!({"type": "point", "color": [1.0, 1.0, 1.0], "intensity": 500.0}),
            json!({"translation": [x0 + size / 2.0, 2.5, size / 2.0]}),
        );
    }
    mesh.add_to(&mut g, wall);
    g
}

/// The sharp-shadow test room: a closed 8 x 4 x 8 m room (white, faces inward) split by a red
/// 3 m high wall at x = 0.5 that leaves a 2 m gap at +z, lit by one 300 cd point light on the
/// −x side. Half the room is in the wall's shadow, with a sharp boundary.
pub fn shadow_room() -> Gltf {
    let mut g = Gltf::new();
    let white = g.material([0.6; 3], [0.0; 3], None, false);
    let red = g.material([0.7, 0.1, 0.1], [0.0; 3], None, false);
    let mut room = MeshData::default();
    room.cuboid(
        Vec3::new(-4.0, 0.0, -4.0),
        Vec3::new(4.0, 4.0, 4.0),
        true,
        4,
    );
    room.add_to(&mut g, white);
    let mut wall = MeshData::default();
    wall.cuboid(
        Vec3::new(0.4, 0.0, -4.0),
        Vec3::new(0.6, 3.0, 2.0),
        false,
        4,
    );
    wall.add_to(&mut g, red);
    g.light(
        json!({"type": "point", "intensity": 300.0}),
        json!({"translation": [-2.0, 2.0, 0.0]}),
    );
    g
}

impl MeshData {
    /// Adds the mesh to `g` on a root node named `name` with `material`.
    pub fn add_named(&self, g: &mut Gltf, material: usize, name: &str) -> usize {
        let m = g.mesh(&self.positions, Some(&self.indices), Some(material), 4);
        let n = g.node(json!({"mesh": m, "name": name}));
        g.root(n);
        n
    }

    /// A table: a `top` x `top` m top 0.05 m thick at `height`, on four 0.06 m legs, standing
    /// at `at` (the centre of its footprint, on the floor).
    pub fn table(&mut self, at: Vec3, top: f32, height: f32) {
        let h = top / 2.0;
        self.cuboid(
            at + Vec3::new(-h, height - 0.05, -h),
            at + Vec3::new(h, height, h),
            false,
            1,
        );
        for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
            let c = at + Vec3::new(sx * (h - 0.05), 0.0, sz * (h - 0.05));
            self.cuboid(
                c - Vec3::new(0.03, 0.0, 0.03),
                c + Vec3::new(0.03, height - 0.05, 0.03),
                false,
                1,
            );
        }
    }
}

/// Lamp colours, one per room or storey, different enough that light through a wall shows.
const LAMPS: [[f32; 3]; 4] = [
    [1.0, 0.25, 0.15],
    [0.2, 0.45, 1.0],
    [0.3, 1.0, 0.35],
    [1.0, 0.85, 0.3],
];

/// Thin walls between rooms lit differently: `rooms` rooms of 6 x `height` x 6 m in a row along +x,
/// each shut off from the next by a solid wall `wall` m thick (0.1 to 0.2 m is what leaks in
/// engines), one table per room, and each room's own point light (red, blue, green, amber in
/// turn) at 2.2 m. Every face is cut `n` x `n`, so the triangle count is set by `n`
/// (about `(20 + 50 rooms) n²`).
pub fn thin_walls(rooms: u32, wall: f32, height: f32, n: u32) -> Gltf {
    let rooms = rooms.max(1);
    let (room, h) = (6.0f32, height);
    let mut g = Gltf::new();
    let white = g.material([0.7, 0.7, 0.7], [0.0; 3], None, false);
    let wood = g.material([0.45, 0.3, 0.15], [0.0; 3], None, false);
    let length = rooms as f32 * room + (rooms - 1) as f32 * wall;
    let mut shell = MeshData::default();
    shell.cuboid(Vec3::ZERO, Vec3::new(length, h, room), true, 4 * n);
    for k in 1..rooms {
        let x = k as f32 * room + (k - 1) as f32 * wall;
        shell.cuboid(
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(x + wall, h, room),
            false,
            4 * n,
        );
    }
    shell.add_to(&mut g, white);
    let mut tables = MeshData::default();
    for k in 0..rooms {
        let x0 = k as f32 * (room + wall);
        tables.table(Vec3::new(x0 + 2.0, 0.0, 3.5), 1.2, 0.75);
        let c = LAMPS[k as usize % LAMPS.len()];
        g.light(
            json!({"type": "point", "color": c, "intensity": 300.0}),
            json!({"translation": [x0 + room / 2.0 + 0.7, 2.2, room / 2.0 - 0.8]}),
        );
    }
    tables.add_to(&mut g, wood);
    g
}

/// A multi-storey building: `storeys` storeys of `height` m in a closed 20 x 12 m shell, each floor a
/// 0.2 m slab with a 4 x 4 m stairwell opening at one end (the storeys see each other only
/// through it), two tables and two point lights per storey in the storey's colour. Every face
/// is cut `n` x `n`. With `navmesh`, a node named `NavMesh` holds an open mesh 2 cm above every
/// floor (the stairwell openings left out): what `--reach mesh=NavMesh` reads.
pub fn storeys(storeys: u32, height: f32, n: u32, navmesh: bool) -> Gltf {
    let storeys = storeys.max(1);
    let (w, d, h, slab) = (20.0f32, 12.0f32, height, 0.2f32);
    let well = (w - 4.0, d - 4.0); // the opening's min corner in x, z
    let mut g = Gltf::new();
    let white = g.material([0.7, 0.68, 0.65], [0.0; 3], None, false);
    let wood = g.material([0.45, 0.3, 0.15], [0.0; 3], None, false);
    let nav = g.material([0.0, 1.0, 0.0], [0.0; 3], None, true);
    let top = storeys as f32 * h;
    let mut shell = MeshData::default();
    shell.cuboid(Vec3::ZERO, Vec3::new(w, top, d), true, 4 * n);
    let mut walk = MeshData::default();
    let mut props = MeshData::default();
    for k in 0..storeys {
        let y = k as f32 * h;
        // The floor of storey k > 0: a slab around the opening, in two cuboids.
        let floor = if k == 0 { 0.0 } else { y };
        if k > 0 {
            shell.cuboid(
                Vec3::new(0.0, y - slab, 0.0),
                Vec3::new(well.0, y, d),
                false,
                2 * n,
            );
            shell.cuboid(
                Vec3::new(well.0, y - slab, 0.0),
                Vec3::new(w, y, well.1),
                false,
                n,
            );
        }
        let lift = Vec3::new(0.0, floor + 0.02, 0.0);
        walk.quad(
            lift,
            Vec3::new(0.0, 0.0, d),
            Vec3::new(well.0, 0.0, 0.0),
            2 * n,
            n,
        );
        if k == 0 {
            walk.quad(
                lift + Vec3::new(well.0, 0.0, 0.0),
                Vec3::new(0.0, 0.0, d),
                Vec3::new(w - well.0, 0.0, 0.0),
                n,
                n,
            );
        } else {
            walk.quad(
                lift + Vec3::new(well.0, 0.0, 0.0),
                Vec3::new(0.0, 0.0, well.1),
                Vec3::new(w - well.0, 0.0, 0.0),
                n,
                n,
            );
        }
        let c = LAMPS[k as usize % LAMPS.len()];
        for x in [4.0f32, 11.0] {
            g.light(
                json!({"type": "point", "color": c, "intensity": 400.0}),
                json!({"translation": [x, floor + h - 0.6, d / 2.0]}),
            );
        }
        props.table(Vec3::new(3.0, floor, 3.0), 1.2, 0.75);
        props.table(Vec3::new(9.0, floor, 8.0), 1.6, 0.75);
    }
    shell.add_to(&mut g, white);
    props.add_to(&mut g, wood);
    if navmesh {
        walk.add_named(&mut g, nav, "NavMesh");
    }
    g
}

/// A town: `blocks` x `blocks` city blocks of `block` m square between streets `street` m wide,
/// on one ground plane, with a sun (a directional light, about 45 degrees high) for a sky to go
/// with, and a street lamp (a warm point light 5 m up) at every crossing. Each block holds a
/// building of 2 to 4 storeys of 3.5 m (set by its place, deterministically): façades of
/// 0.2 m walls with a 1.2 x 1.5 m window in every 4 m bay of every storey, a floor slab per
/// storey, a roof, and a wall across the middle with a door on each storey, so that every
/// storey has two rooms lit through their windows. A town of 20 blocks of 40 m and 10 m
/// streets is 1 km across and about 750k triangles.
pub fn town(blocks: u32, block: f32, street: f32) -> Gltf {
    let blocks = blocks.max(1);
    let (storey, wall, bay) = (3.5f32, 0.2f32, 4.0f32);
    let (win_w, sill, win_h) = (1.2f32, 0.9f32, 1.5f32);
    let mut g = Gltf::new();
    let ground_m = g.material([0.35, 0.35, 0.33], [0.0; 3], None, false);
    let facade_m = g.material([0.7, 0.62, 0.55], [0.0; 3], None, false);
    let inner_m = g.material([0.8, 0.8, 0.78], [0.0; 3], None, false);
    let size = blocks as f32 * (block + street) + street;
    let mut ground = MeshData::default();
    let cells = (size / 10.0).ceil() as u32;
    ground.quad(Vec3::ZERO, Vec3::Z * size, Vec3::X * size, cells, cells);
    ground.add_to(&mut g, ground_m);
    let (mut facade, mut inner) = (MeshData::default(), MeshData::default());
    // A wall piece: the rectangle `o + s u + t v` as two faces `wall` apart along `n` (the
    // outward normal), each facing away from the other.
    let piece = |m: &mut MeshData, o: Vec3, u: Vec3, v: Vec3, n: Vec3| {
        if u.length() < 1e-3 || v.length() < 1e-3 {
            return;
        }
        // u × v points along n for the outer face.
        let (a, b) = if u.cross(v).dot(n) > 0.0 {
            (u, v)
        } else {
            (v, u)
        };
        m.quad(o, a, b, 1, 1);
        m.quad(o - n * wall, b, a, 1, 1);
    };
    for bz in 0..blocks {
        for bx in 0..blocks {
            // 2 to 4 storeys, from the block's place.
            let h = (bx.wrapping_mul(7) ^ bz.wrapping_mul(13)).wrapping_mul(2_654_435_761) >> 30;
            let storeys = 2 + h % 3;
            let top = storeys as f32 * storey;
            let min = Vec3::new(
                street + bx as f32 * (block + street),
                0.0,
                street + bz as f32 * (block + street),
            );
            let max = min + Vec3::new(block, top, block);
            // Façades: per side, per storey, per bay, the wall around one window.
            let sides = [
                (min, Vec3::X, Vec3::NEG_Z),                          // z = min: faces -z
                (Vec3::new(max.x, 0.0, max.z), Vec3::NEG_X, Vec3::Z), // z = max
                (Vec3::new(min.x, 0.0, max.z), Vec3::NEG_Z, Vec3::NEG_X), // x = min
                (Vec3::new(max.x, 0.0, min.z), Vec3::Z, Vec3::X),     // x = max
            ];
            let bays = (block / bay).floor().max(1.0) as u32;
            let bw = block / bays as f32;
            for (o, along, out) in sides {
                for s in 0..storeys {
                    let y = s as f32 * storey;
                    for k in 0..bays {
                        let base = o + along * (k as f32 * bw) + Vec3::Y * y;
                        let side = (bw - win_w) / 2.0;
                        let up = Vec3::Y;
                        // Below the sill, above the lintel, left and right of the window.
                        piece(&mut facade, base, along * bw, up * sill, out);
                        piece(
                            &mut facade,
                            base + up * (sill + win_h),
                            along * bw,
                            up * (storey - sill - win_h),
                            out,
                        );
                        piece(&mut facade, base + up * sill, along * side, up * win_h, out);
                        piece(
                            &mut facade,
                            base + up * sill + along * (side + win_w),
                            along * side,
                            up * win_h,
                            out,
                        );
                    }
                }
            }
            // Floor slabs (the ground floor is the ground) and the roof, inside the walls.
            for s in 1..=storeys {
                let y = s as f32 * storey;
                inner.cuboid(
                    Vec3::new(min.x + wall, y - 0.2, min.z + wall),
                    Vec3::new(max.x - wall, y, max.z - wall),
                    false,
                    1,
                );
            }
            // The wall across the middle, a 1 m door in it on each storey.
            let xm = (min.x + max.x) / 2.0;
            for s in 0..storeys {
                let y = s as f32 * storey;
                let (z0, z1) = (min.z + wall, max.z - wall);
                let door = (z0 + z1) / 2.0;
                inner.cuboid(
                    Vec3::new(xm - 0.1, y, z0),
                    Vec3::new(xm + 0.1, y + storey - 0.2, door - 0.5),
                    false,
                    1,
                );
                inner.cuboid(
                    Vec3::new(xm - 0.1, y, door + 0.5),
                    Vec3::new(xm + 0.1, y + storey - 0.2, z1),
                    false,
                    1,
                );
                inner.cuboid(
                    Vec3::new(xm - 0.1, y + 2.1, door - 0.5),
                    Vec3::new(xm + 0.1, y + storey - 0.2, door + 0.5),
                    false,
                    1,
                );
            }
        }
    }
    facade.add_to(&mut g, facade_m);
    inner.add_to(&mut g, inner_m);
    // The sun: down and to the side, about 45 degrees high (a node's -z is the light's way).
    g.light(
        json!({"type": "directional", "color": [1.0, 0.95, 0.85], "intensity": 3.0}),
        json!({"rotation": [-0.3535534, 0.3535534, 0.1464466, 0.8535534]}),
    );
    for j in 0..=blocks {
        for i in 0..=blocks {
            let x = i as f32 * (block + street) + street / 2.0;
            let z = j as f32 * (block + street) + street / 2.0;
            g.light(
                json!({"type": "point", "color": [1.0, 0.8, 0.55], "intensity": 400.0, "range": 40.0}),
                json!({"translation": [x, 5.0, z]}),
            );
        }
    }
    g
}
