// Closest hits of a batch of rays through the CPU's own 8-wide compressed tree (obvhs's CWBVH
// nodes, Ylitie et al. 2017): measured against the BVH2 kernel, not used by the bake (the entry
// point is `closest_hit_entry.wgsl`).
// Traversal as the CPU's (`bvh::traverse`): the eight children tested at once from their
// quantized boxes, hit children kept with their entry distance, visited nearest first, stack
// entries that start beyond the closest hit dropped.

// obvhs's CwBvhNode, 80 bytes: the quantization origin, the three exponents and the inner-child
// mask as bytes of one word, the first inner child and first triangle, then per child its
// metadata and quantized box planes, eight bytes each (two words, little-endian).
struct CwNode {
    p: vec3f,
    e_imask: u32,
    child_base: u32,
    prim_base: u32,
    child_meta: vec2u,
    min_x: vec2u,
    max_x: vec2u,
    min_y: vec2u,
    max_y: vec2u,
    min_z: vec2u,
    max_z: vec2u,
}

// Leaf references: bit 31, the first triangle << 2, and the count (1 to 3).
const LEAF: u32 = 0x80000000u;
// Up to 7 pending children per level; the host refuses deeper trees.
const CW_STACK: u32 = 128u;

@group(0) @binding(1) var<storage, read> cw_nodes: array<CwNode>;
// Unused here; `common.wgsl`'s BVH2 traversal names it.
@group(0) @binding(5) var<storage, read> nodes: array<Node>;

fn byte_of(v: vec2u, i: u32) -> f32 {
    let w = select(v.x, v.y, i >= 4u);
    return f32((w >> ((i & 3u) * 8u)) & 0xffu);
}

fn closest(o: vec3f, d: vec3f, t_max: f32) -> HitInfo {
    var best = HitInfo(t_max, 0.0, 0.0, NO_HIT);
    if arrayLength(&cw_nodes) == 0u {
        return best;
    }
    let inv = safe_inv(d);
    let neg = inv < vec3f(0.0);
    var stack: array<vec2u, CW_STACK>;
    var sp = 0u;
    var next = vec2u(0u, 0u);
    var has_next = true;
    loop {
        var r = 0u;
        var t_entry = 0.0;
        if has_next {
            r = next.x;
            t_entry = bitcast<f32>(next.y);
            has_next = false;
        } else if sp > 0u {
            sp -= 1u;
            r = stack[sp].x;
            t_entry = bitcast<f32>(stack[sp].y);
        } else {
            break;
        }
        if t_entry > best.t {
            continue;
        }
        if (r & LEAF) != 0u {
            let first = (r & ~LEAF) >> 2u;
            for (var k = 0u; k < (r & 3u); k++) {
                let slot = first + k;
                let h = intersect(tris[slot], o, d);
                if h.x > 0.0 && (h.x < best.t || (h.x == best.t && slot < best.slot)) {
                    best = HitInfo(h.x, h.y, h.z, slot);
                }
            }
            continue;
        }
        let n = cw_nodes[r];
        let ex = vec3f(bitcast<f32>((n.e_imask & 0xffu) << 23u),
                       bitcast<f32>(((n.e_imask >> 8u) & 0xffu) << 23u),
                       bitcast<f32>(((n.e_imask >> 16u) & 0xffu) << 23u));
        let imask = n.e_imask >> 24u;
        let s = ex * inv;
        let off = (n.p - o) * inv;
        // Hit children, sorted by entry distance (insertion into at most 8).
        var kid_ref: array<u32, 8>;
        var kid_t: array<f32, 8>;
        var count = 0u;
        for (var i = 0u; i < 8u; i++) {
            let cmeta = u32(byte_of(n.child_meta, i));
            if cmeta == 0u {
                continue;
            }
            let lx = select(byte_of(n.min_x, i), byte_of(n.max_x, i), neg.x);
            let hx = select(byte_of(n.max_x, i), byte_of(n.min_x, i), neg.x);
            let ly = select(byte_of(n.min_y, i), byte_of(n.max_y, i), neg.y);
            let hy = select(byte_of(n.max_y, i), byte_of(n.min_y, i), neg.y);
            let lz = select(byte_of(n.min_z, i), byte_of(n.max_z, i), neg.z);
            let hz = select(byte_of(n.max_z, i), byte_of(n.min_z, i), neg.z);
            let tn = max(max(lx * s.x + off.x, ly * s.y + off.y), max(lz * s.z + off.z, 0.0));
            let tf = min(min(hx * s.x + off.x, hy * s.y + off.y), min(hz * s.z + off.z, best.t));
            if tn > tf {
                continue;
            }
            var child: u32;
            if (imask & (1u << i)) != 0u {
                child = n.child_base + countOneBits(imask & ((1u << i) - 1u));
            } else {
                child = LEAF | ((n.prim_base + (cmeta & 31u)) << 2u) | countOneBits(cmeta >> 5u);
            }
            var j = count;
            while j > 0u && kid_t[j - 1u] > tn {
                kid_ref[j] = kid_ref[j - 1u];
                kid_t[j] = kid_t[j - 1u];
                j -= 1u;
            }
            kid_ref[j] = child;
            kid_t[j] = tn;
            count += 1u;
        }
        if count == 0u {
            continue;
        }
        // The farthest go on the stack first; the nearest is visited next.
        for (var k = count - 1u; k >= 1u; k--) {
            if sp < CW_STACK {
                stack[sp] = vec2u(kid_ref[k], bitcast<u32>(kid_t[k]));
                sp += 1u;
            }
        }
        next = vec2u(kid_ref[0], bitcast<u32>(kid_t[0]));
        has_next = true;
    }
    return best;
}
