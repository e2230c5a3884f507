// Closest hits of a batch of rays through the BVH2: the traversal parity test and the
// classification rays (the entry point is `closest_hit_entry.wgsl`).

@group(0) @binding(1) var<storage, read> nodes: array<Node>;

fn closest(o: vec3f, d: vec3f, t_max: f32) -> HitInfo {
    return trace(o, d, t_max, false);
}
