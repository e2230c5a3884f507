// The radiance integrator of `crate::radiance`, one workgroup per probe: its 64 invocations
// share the probe's directions, each traces whole paths (Lambertian bounces, emission on every
// hit, next-event estimation to punctual lights and emitters with the power heuristic, the
// sky on escape, Russian roulette from the third bounce on) and projects them onto real L2 SH
// (the basis of `lpnn_core::sh`, coefficients of radiance), then the group sums in a fixed
// order, so a probe's result does not depend on the dispatch.

struct Params {
    // Probes in this dispatch, directions per probe, surface reflections followed.
    probes: u32,
    samples: u32,
    bounces: u32,
    lights: u32,
    seed: vec2u,
    emitters: u32,
    // 0: black, 1: constant, 2: equirectangular.
    sky_kind: u32,
    sky_constant: vec3f,
    // Ray origin offset off surfaces, metres.
    eps: f32,
    sky_size: vec2u,
    textures: u32,
    _pad: u32,
}

struct Material {
    base: vec4f,
    emissive: vec3f,
    double_sided: u32,
    base_xf0: vec4f,
    base_xf1: vec2f,
    base_tex: i32,
    base_set: u32,
    em_xf0: vec4f,
    em_xf1: vec2f,
    em_tex: i32,
    em_set: u32,
}

struct Light {
    position: vec3f,
    // 0: point, 1: spot, 2: directional.
    kind: u32,
    direction: vec3f,
    has_range: u32,
    intensity: vec3f,
    range: f32,
    cos_inner: f32,
    cos_outer: f32,
    _pad0: u32,
    _pad1: u32,
}

// Per probe: position and its stream id (low half), then the rows of its random rotation,
// the stream id's high half in the first row's w.
struct Probe {
    position: vec3f,
    stream_lo: u32,
    row0: vec4f,
    row1: vec4f,
    row2: vec4f,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> nodes: array<Node>;
@group(0) @binding(2) var<storage, read> tris: array<Tri>;
// Per scene triangle, three texels of uv: (set 0, set 1) for each vertex.
@group(0) @binding(3) var<storage, read> tri_uv: array<vec4f>;
@group(0) @binding(4) var<storage, read> tri_material: array<u32>;
@group(0) @binding(5) var<storage, read> materials: array<Material>;
// The sRGB decoding table (256 entries), then per texture (offset, width, height, wrap s | t << 4),
// then the texels as packed RGBA8.
@group(0) @binding(6) var<storage, read> textures: array<u32>;
@group(0) @binding(7) var<storage, read> lights: array<Light>;
// Per emitter: (scene triangle, cumulative probability as bits).
@group(0) @binding(8) var<storage, read> emitters: array<vec2u>;
// Per scene triangle: the area density of emitter sampling.
@group(0) @binding(9) var<storage, read> area_pdf: array<f32>;
@group(0) @binding(10) var<storage, read> sky: array<vec4f>;
@group(0) @binding(11) var<storage, read> probes: array<Probe>;
// The spherical-Fibonacci directions of `lpnn_core::sphere::fibonacci_point` for `samples`.
@group(0) @binding(12) var<storage, read> fib: array<vec4f>;
// 27 per probe: coefficient-major, RGB within.
@group(0) @binding(13) var<storage, read_write> sh_out: array<f32>;

const PI: f32 = 3.14159265358979;
const GROUP: u32 = 64u;
var<workgroup> partial: array<array<f32, 27>, GROUP>;

fn sh_basis(d: vec3f) -> array<f32, 9> {
    let x = d.x;
    let y = d.y;
    let z = d.z;
    return array<f32, 9>(
        0.28209479177387814,
        0.4886025119029199 * y,
        0.4886025119029199 * z,
        0.4886025119029199 * x,
        1.0925484305920792 * x * y,
        1.0925484305920792 * y * z,
        0.31539156525252005 * (3.0 * z * z - 1.0),
        1.0925484305920792 * x * z,
        0.5462742152960396 * (x * x - y * y),
    );
}

fn wrap_coord(x: i32, n: u32, mode: u32) -> u32 {
    let ni = i32(n);
    if mode == 1u {
        return u32(clamp(x, 0, ni - 1));
    }
    let r = ((x % ni) + ni) % ni;
    if mode == 2u {
        let p = ((x % (2 * ni)) + 2 * ni) % (2 * ni);
        return u32(select(2 * ni - 1 - p, p, p < ni));
    }
    return u32(r);
}

fn texel(base: u32, width: u32, x: u32, y: u32) -> vec3f {
    let t = textures[base + y * width + x];
    return vec3f(bitcast<f32>(textures[t & 0xffu]), bitcast<f32>(textures[(t >> 8u) & 0xffu]),
        bitcast<f32>(textures[(t >> 16u) & 0xffu]));
}

// Bilinear, linear-RGB sample as `Texture::sample`.
fn sample_texture(tex: u32, uv: vec2f) -> vec3f {
    let info = 256u + 4u * tex;
    let base = textures[info];
    let w = textures[info + 1u];
    let h = textures[info + 2u];
    let wrap = textures[info + 3u];
    let x = uv.x * f32(w) - 0.5;
    let y = uv.y * f32(h) - 0.5;
    // Non-finite coordinates give black, as on the CPU.
    if !(abs(x) < 1.0e30 && abs(y) < 1.0e30) {
        return vec3f(0.0);
    }
    let x0 = floor(x);
    let y0 = floor(y);
    let fx = x - x0;
    let fy = y - y0;
    let xi = i32(x0);
    let yi = i32(y0);
    let px0 = wrap_coord(xi, w, wrap & 15u);
    let px1 = wrap_coord(xi + 1, w, wrap & 15u);
    let py0 = wrap_coord(yi, h, wrap >> 4u);
    let py1 = wrap_coord(yi + 1, h, wrap >> 4u);
    return texel(base, w, px0, py0) * ((1.0 - fx) * (1.0 - fy)) + texel(base, w, px1, py0) * (fx * (1.0 - fy))
        + texel(base, w, px0, py1) * ((1.0 - fx) * fy) + texel(base, w, px1, py1) * (fx * fy);
}

fn material_uv(tri: u32, u: f32, v: f32, uv_set: u32, xf0: vec4f, xf1: vec2f) -> vec2f {
    let a = tri_uv[3u * tri];
    let b = tri_uv[3u * tri + 1u];
    let c = tri_uv[3u * tri + 2u];
    let s = select(a.xy, a.zw, uv_set == 1u) * (1.0 - u - v) + select(b.xy, b.zw, uv_set == 1u) * u
        + select(c.xy, c.zw, uv_set == 1u) * v;
    return vec2f(xf0.x * s.x + xf0.z * s.y + xf1.x, xf0.y * s.x + xf0.w * s.y + xf1.y);
}

fn albedo(tri: u32, u: f32, v: f32) -> vec3f {
    let m = materials[tri_material[tri]];
    if m.base_tex < 0 {
        return m.base.xyz;
    }
    return m.base.xyz * sample_texture(u32(m.base_tex), material_uv(tri, u, v, m.base_set, m.base_xf0, m.base_xf1));
}

fn emission(tri: u32, u: f32, v: f32, front: bool) -> vec3f {
    let m = materials[tri_material[tri]];
    if all(m.emissive == vec3f(0.0)) || !(front || m.double_sided != 0u) {
        return vec3f(0.0);
    }
    if m.em_tex < 0 {
        return m.emissive;
    }
    return m.emissive * sample_texture(u32(m.em_tex), material_uv(tri, u, v, m.em_set, m.em_xf0, m.em_xf1));
}

fn sky_radiance(d: vec3f) -> vec3f {
    if params.sky_kind == 1u {
        return params.sky_constant;
    }
    if params.sky_kind == 2u {
        let w = params.sky_size.x;
        let h = params.sky_size.y;
        let u = 0.5 + atan2(d.x, -d.z) / (2.0 * PI);
        let v = acos(clamp(d.y, -1.0, 1.0)) / PI;
        let x = min(u32(max(u * f32(w), 0.0)), w - 1u);
        let y = min(u32(max(v * f32(h), 0.0)), h - 1u);
        return sky[y * w + x].xyz;
    }
    return vec3f(0.0);
}

// Irradiance, unit direction toward the light and distance (a negative distance: no light
// here), as `Light::incident`.
struct Incident {
    irradiance: vec3f,
    dist: f32,
    wi: vec3f,
}

fn incident(l: Light, p: vec3f) -> Incident {
    if l.kind == 2u {
        return Incident(l.intensity, 3.4e38, -l.direction);
    }
    let to = l.position - p;
    let d2 = dot(to, to);
    if d2 <= 1e-12 {
        return Incident(vec3f(0.0), -1.0, vec3f(0.0));
    }
    let d = sqrt(d2);
    let wi = to / d;
    var atten = 1.0 / d2;
    if l.has_range != 0u {
        let q = d / l.range;
        atten *= clamp(1.0 - q * q * q * q, 0.0, 1.0);
    }
    if l.kind == 1u {
        let cd = dot(-wi, l.direction);
        let t = clamp((cd - l.cos_outer) / max(l.cos_inner - l.cos_outer, 1e-4), 0.0, 1.0);
        atten *= t * t;
    }
    if !(atten > 0.0) {
        return Incident(vec3f(0.0), -1.0, vec3f(0.0));
    }
    return Incident(l.intensity * atten, d, wi);
}

fn shadow_limit(dist: f32) -> f32 {
    return select(3.4e38, dist * (1.0 - 1e-4), dist < 3.0e38);
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let a2 = a * a;
    let b2 = b * b;
    return select(0.0, a2 / (a2 + b2), a2 + b2 > 0.0);
}

// An emitter sample seen from p: the direction toward it (w = distance, negative when it cannot
// contribute) and its MIS-weighted contribution, as `Tracer::emitter_sample`. `has_n` false: at
// the probe (uniform sphere sampling is the other strategy).
struct EmitterSample {
    wi: vec3f,
    dist: f32,
    value: vec3f,
}

fn emitter_sample(p: vec3f, n: vec3f, has_n: bool, state: ptr<function, u32>) -> EmitterSample {
    let none = EmitterSample(vec3f(0.0), -1.0, vec3f(0.0));
    let x = rand(state);
    // The first emitter whose cumulative probability reaches x.
    var lo = 0u;
    var hi = params.emitters;
    while lo < hi {
        let mid = (lo + hi) / 2u;
        if bitcast<f32>(emitters[mid].y) < x {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    let tri = emitters[min(lo, params.emitters - 1u)].x;
    var u = rand(state);
    var v = rand(state);
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    // The scene triangle's vertices: found through its leaf slot's copy.
    let slot = tri_slot(tri);
    let t = tris[slot];
    let pos = t.v0 + t.e1 * u + t.e2 * v;
    let ng = cross(t.e1, t.e2);
    let nl = length(ng);
    if nl <= 0.0 {
        return none;
    }
    let normal = ng / nl;
    let to = pos - p;
    let d2 = dot(to, to);
    if d2 <= 0.0 {
        return none;
    }
    let dist = sqrt(d2);
    let wi = to / dist;
    let cos_x = select(1.0, dot(n, wi), has_n);
    let cos_y = abs(dot(normal, wi));
    if cos_x <= 0.0 || cos_y <= 1e-8 {
        return none;
    }
    let le = emission(tri, u, v, dot(normal, wi) < 0.0);
    if all(le == vec3f(0.0)) {
        return none;
    }
    let pdf_light = area_pdf[tri] * d2 / cos_y;
    let pdf_other = select(1.0 / (4.0 * PI), cos_x / PI, has_n);
    return EmitterSample(wi, dist, le * cos_x * power_heuristic(pdf_light, pdf_other) / pdf_light);
}

// Leaf slot of a scene triangle: the inverse permutation, stored after the uv texels.
fn tri_slot(tri: u32) -> u32 {
    return bitcast<u32>(tri_uv[3u * arrayLength(&tri_material) + tri / 4u][tri % 4u]);
}

// Orthonormal tangents of n (Duff et al. 2017), as glam's `any_orthonormal_pair`.
fn tangents(n: vec3f) -> array<vec3f, 2> {
    let sign = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    return array<vec3f, 2>(vec3f(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), vec3f(b, sign + n.y * n.y * a, -n.y));
}

fn cosine_hemisphere(n: vec3f, state: ptr<function, u32>) -> vec3f {
    let u1 = rand(state);
    let u2 = rand(state);
    let r = sqrt(u1);
    let phi = 2.0 * PI * u2;
    let tb = tangents(n);
    let z = sqrt(max(1.0 - u1, 0.0));
    return normalize(tb[0] * (r * cos(phi)) + tb[1] * (r * sin(phi)) + n * z);
}

fn occluded(o: vec3f, d: vec3f, t_max: f32) -> bool {
    return trace(o, d, t_max, true).slot != NO_HIT;
}

// Radiance arriving at p from d along one path.
fn path_radiance(p: vec3f, d0: vec3f, state: ptr<function, u32>) -> vec3f {
    let sample_emitters = params.emitters > 0u;
    var l = vec3f(0.0);
    var beta = vec3f(1.0);
    var o = p;
    var d = d0;
    var prev_pdf = 1.0 / (4.0 * PI);
    for (var depth = 0u; depth <= params.bounces; depth++) {
        let h = trace(o, d, 3.4e38, false);
        if h.slot == NO_HIT {
            l += beta * sky_radiance(d);
            break;
        }
        let t = tris[h.slot];
        let tri = t.original;
        let ng = normalize(cross(t.e1, t.e2));
        let front = dot(ng, d) < 0.0;
        let e = emission(tri, h.u, h.v, front);
        if any(e != vec3f(0.0)) {
            var w = 1.0;
            if sample_emitters {
                let cos_y = max(abs(dot(ng, d)), 1e-8);
                w = power_heuristic(prev_pdf, area_pdf[tri] * h.t * h.t / cos_y);
            }
            l += beta * e * w;
        }
        if depth == params.bounces {
            break;
        }
        let m = materials[tri_material[tri]];
        if !front && m.double_sided == 0u {
            break;
        }
        let n = select(-ng, ng, front);
        let a = albedo(tri, h.u, h.v);
        let x = o + d * h.t + n * params.eps;
        let reflect = beta * a / PI;
        for (var k = 0u; k < params.lights; k++) {
            let inc = incident(lights[k], x);
            if inc.dist >= 0.0 {
                let c = dot(n, inc.wi);
                if c > 0.0 && !occluded(x, inc.wi, shadow_limit(inc.dist)) {
                    l += reflect * inc.irradiance * c;
                }
            }
        }
        if sample_emitters {
            let s = emitter_sample(x, n, true, state);
            if s.dist > 0.0 && !occluded(x, s.wi, s.dist * (1.0 - 1e-4)) {
                l += reflect * s.value;
            }
        }
        beta *= a;
        if depth >= 2u {
            let q = min(max(max(beta.x, beta.y), beta.z), 0.95);
            if q <= 0.0 || rand(state) > q {
                break;
            }
            beta /= q;
        }
        if all(beta == vec3f(0.0)) {
            break;
        }
        d = cosine_hemisphere(n, state);
        o = x;
        prev_pdf = max(dot(n, d), 1e-8) / PI;
    }
    return l;
}

fn add(acc: ptr<function, array<f32, 27>>, d: vec3f, radiance: vec3f) {
    let y = sh_basis(d);
    for (var i = 0u; i < 9u; i++) {
        (*acc)[3u * i] += radiance.x * y[i];
        (*acc)[3u * i + 1u] += radiance.y * y[i];
        (*acc)[3u * i + 2u] += radiance.z * y[i];
    }
}

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3u, @builtin(local_invocation_index) lid: u32,
        @builtin(num_workgroups) groups: vec3u) {
    let probe_index = wid.x + wid.y * groups.x;
    // Uniform per workgroup: the whole group leaves together, before any barrier.
    if probe_index >= params.probes {
        return;
    }
    let probe = probes[probe_index];
    let p = probe.position;
    let stream = vec2u(probe.stream_lo, bitcast<u32>(probe.row0.w));
    let n = params.samples;
    let w = 4.0 * PI / f32(n);
    var acc: array<f32, 27>;
    for (var i = lid; i < n; i += GROUP) {
        var state = rng_key(params.seed, stream, 2u * i);
        let f = fib[i].xyz;
        let dir = normalize(vec3f(dot(probe.row0.xyz, f), dot(probe.row1.xyz, f), dot(probe.row2.xyz, f)));
        add(&acc, dir, path_radiance(p, dir, &state) * w);
        // One emitter sample per direction at the probe itself, from its own stream.
        if params.emitters > 0u {
            var es = rng_key(params.seed, stream, 2u * i + 1u);
            let s = emitter_sample(p, vec3f(0.0), false, &es);
            if s.dist > 0.0 && !occluded(p, s.wi, s.dist * (1.0 - 1e-4)) {
                add(&acc, s.wi, s.value / f32(n));
            }
        }
    }
    // The exact deltas of the punctual lights, once per probe.
    if lid == 0u {
        for (var k = 0u; k < params.lights; k++) {
            let inc = incident(lights[k], p);
            if inc.dist >= 0.0 && !occluded(p, inc.wi, shadow_limit(inc.dist)) {
                add(&acc, inc.wi, inc.irradiance);
            }
        }
    }
    partial[lid] = acc;
    workgroupBarrier();
    if lid < 27u {
        var s = 0.0;
        for (var k = 0u; k < GROUP; k++) {
            s += partial[k][lid];
        }
        sh_out[27u * probe_index + lid] = s;
    }
}
