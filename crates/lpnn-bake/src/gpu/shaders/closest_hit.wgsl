// Closest hits of a batch of rays: the traversal parity test and the classification rays.

@group(0) @binding(0) var<uniform> params: HitParams;
@group(0) @binding(1) var<storage, read> nodes: array<Node>;
@group(0) @binding(2) var<storage, read> tris: array<Tri>;
// Per ray: origin and t_max, then the unit direction.
@group(0) @binding(3) var<storage, read> rays: array<vec4f>;
// Per ray: t, u, v and the scene triangle (NO_HIT when it escaped) with bit 31 set on a
// front-face hit.
@group(0) @binding(4) var<storage, read_write> hits: array<vec4u>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3u, @builtin(num_workgroups) groups: vec3u) {
    let i = gid.x + gid.y * groups.x * 64u;
    if i >= params.count {
        return;
    }
    let o = rays[2u * i];
    let d = rays[2u * i + 1u].xyz;
    let h = trace(o.xyz, d, o.w, false);
    if h.slot == NO_HIT {
        hits[i] = vec4u(0u, 0u, 0u, NO_HIT);
        return;
    }
    let tri = tris[h.slot];
    let front = dot(cross(tri.e1, tri.e2), d) < 0.0;
    hits[i] = vec4u(bitcast<u32>(h.t), bitcast<u32>(h.u), bitcast<u32>(h.v),
        tri.original | select(0u, 0x80000000u, front));
}
