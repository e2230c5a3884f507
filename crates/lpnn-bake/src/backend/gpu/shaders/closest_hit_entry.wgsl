// The entry point of the closest-hit kernels, appended to `closest_hit.wgsl` (BVH2) and
// `closest_hit_cwbvh.wgsl` (the CPU's 8-wide tree), each of which declares its tree at binding 1
// and defines `closest(o, d, t_max) -> HitInfo` over it.

// How many rays the dispatch traces.
struct HitParams {
    count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: HitParams;
// Triangles in the tree's leaf order.
@group(0) @binding(2) var<storage, read> tris: array<Tri>;
// Per ray: origin and t_max, then the unit direction.
@group(0) @binding(3) var<storage, read> rays: array<vec4f>;
// Per ray: t, u, v and the scene triangle (NO_HIT when it escaped). The host derives the face
// from the triangle's winding, as the CPU does.
@group(0) @binding(4) var<storage, read_write> hits: array<vec4u>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) groups: vec3u) {
    let i = gid.x + gid.y * groups.x * 64u;
    if i >= params.count {
        return;
    }
    let o = rays[2u * i];
    let h = closest(o.xyz, rays[2u * i + 1u].xyz, o.w);
    if h.slot == NO_HIT {
        hits[i] = vec4u(0u, 0u, 0u, NO_HIT);
        return;
    }
    hits[i] = vec4u(bitcast<u32>(h.t), bitcast<u32>(h.u), bitcast<u32>(h.v), tris[h.slot].original);
}
