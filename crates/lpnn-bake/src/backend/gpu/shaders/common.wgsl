// Shared by every kernel (prepended to each): the BVH2 traversal, the triangle test and the
// 32-bit counter-based random numbers. Geometry is in the scene's local (recentred) frame,
// metres, glTF's axes (right-handed, +Y up), as on the CPU.

// A BVH2 node: a leaf when `count > 0` (its triangle is `tris[first]`), else its children
// are `first` and `first + 1`. The layout of obvhs's 32-byte node.
struct Node {
    lo: vec3f,
    count: u32,
    hi: vec3f,
    first: u32,
}

// A triangle in leaf order: vertex 0, the two edges from it, and its index in the scene.
struct Tri {
    v0: vec3f,
    original: u32,
    e1: vec3f,
    _pad0: u32,
    e2: vec3f,
    _pad1: u32,
}

struct HitInfo {
    t: f32,
    u: f32,
    v: f32,
    // Leaf slot of the hit triangle; NO_HIT when the ray escaped.
    slot: u32,
}

const NO_HIT: u32 = 0xffffffffu;

// Deeper trees are refused on the host (the stack lives in registers).
const STACK: u32 = 64u;

// Large but finite reciprocals along axis-parallel directions, as the CPU's kernel.
fn safe_inv(d: vec3f) -> vec3f {
    let eps = 1.1920929e-7;
    let big = 1.0 / eps;
    return vec3f(
        select(1.0 / d.x, select(big, -big, d.x < 0.0), abs(d.x) <= eps),
        select(1.0 / d.y, select(big, -big, d.y < 0.0), abs(d.y) <= eps),
        select(1.0 / d.z, select(big, -big, d.z < 0.0), abs(d.z) <= eps),
    );
}

// Entry distance of the ray into a box, or a huge value when it misses within (0, t_max).
fn slab(n: Node, o: vec3f, inv: vec3f, t_max: f32) -> f32 {
    let a = (n.lo - o) * inv;
    let b = (n.hi - o) * inv;
    let near = max(max(min(a.x, b.x), min(a.y, b.y)), max(min(a.z, b.z), 0.0));
    let far = min(min(max(a.x, b.x), max(a.y, b.y)), min(max(a.z, b.z), t_max));
    return select(3.4e38, near, near <= far);
}

// (t, u, v) of the crossing, edges included, as `PreparedTriangle::intersect`; t <= 0 misses.
fn intersect(tri: Tri, o: vec3f, d: vec3f) -> vec3f {
    let p = cross(d, tri.e2);
    let inv = 1.0 / dot(tri.e1, p);
    let s = o - tri.v0;
    let u = dot(s, p) * inv;
    let q = cross(s, tri.e1);
    let v = dot(d, q) * inv;
    let t = dot(tri.e2, q) * inv;
    let ok = u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0;
    return select(vec3f(-1.0, 0.0, 0.0), vec3f(t, u, v), ok);
}

// The nearest hit with t in (0, t_max], or, with `any`, the first found with t in (0, t_max).
fn trace(o: vec3f, d: vec3f, t_max: f32, any: bool) -> HitInfo {
    var best = HitInfo(t_max, 0.0, 0.0, NO_HIT);
    if arrayLength(&tris) == 0u {
        return best;
    }
    let inv = safe_inv(d);
    var stack: array<u32, STACK>;
    var sp = 0u;
    var node = 0u;
    if slab(nodes[0], o, inv, t_max) > 3.0e38 {
        return best;
    }
    loop {
        let n = nodes[node];
        if n.count > 0u {
            let h = intersect(tris[n.first], o, d);
            if h.x > 0.0 && (h.x < best.t || (!any && h.x == best.t && best.slot == NO_HIT)) {
                best = HitInfo(h.x, h.y, h.z, n.first);
                if any {
                    return best;
                }
            }
        } else {
            let ta = slab(nodes[n.first], o, inv, best.t);
            let tb = slab(nodes[n.first + 1u], o, inv, best.t);
            let hit_a = ta < 3.0e38;
            let hit_b = tb < 3.0e38;
            if hit_a && hit_b {
                let a_first = ta <= tb;
                let near = select(n.first + 1u, n.first, a_first);
                let far = select(n.first, n.first + 1u, a_first);
                if sp < STACK {
                    stack[sp] = far;
                    sp += 1u;
                }
                node = near;
                continue;
            } else if hit_a {
                node = n.first;
                continue;
            } else if hit_b {
                node = n.first + 1u;
                continue;
            }
        }
        if sp == 0u {
            break;
        }
        sp -= 1u;
        node = stack[sp];
    }
    return best;
}

// PCG's output permutation as a hash (Jarzynski and Olano 2020, "Hash functions for GPU
// rendering"): 32-bit integer arithmetic only, which WGSL has.
fn pcg_hash(v: u32) -> u32 {
    let s = v * 747796405u + 2891336453u;
    let w = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    return (w >> 22u) ^ w;
}

// A path's stream: counter-based, keyed by the seed, the probe's stream and the direction.
fn rng_key(seed: vec2u, stream: vec2u, path: u32) -> u32 {
    return pcg_hash(path ^ pcg_hash(stream.x ^ pcg_hash(stream.y ^ pcg_hash(seed.y ^ pcg_hash(seed.x)))));
}

// Uniform in [0, 1) with 24 bits, advancing the stream.
fn rand(state: ptr<function, u32>) -> f32 {
    *state = *state * 747796405u + 2891336453u;
    let s = *state;
    let w = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    return f32(((w >> 22u) ^ w) >> 8u) * (1.0 / 16777216.0);
}
