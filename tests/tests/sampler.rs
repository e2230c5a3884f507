//! The runtime sampler against the tetrahedralization `lpnn eval` measures with: the same
//! lighting at every point, inside and outside the hull, on random, grid and degenerate probe
//! sets, from any hint, after a round trip through the file.

use glam::{DVec3, Vec3};
use lpnn_core::layout::{Layout, Provenance};
use lpnn_core::sampler::{Hint, Sampler};
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::Tetrahedralization;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// SH that varies with position, so that a wrong cell shows.
fn lit(p: DVec3) -> Sh9Rgb {
    let mut s = Sh9Rgb::ZERO;
    for (k, c) in s.coeffs.iter_mut().enumerate() {
        let f = (p.x * (k as f64 + 1.0)).sin() + p.y * 0.3 - p.z * 0.1 * k as f64;
        *c = [f as f32, (f * 0.5) as f32 + 1.0, (p.z as f32) * 0.2];
    }
    s
}

/// A layout of `points`, written and read back as an engine would.
fn layout(points: &[DVec3]) -> (Layout, Tetrahedralization, Vec<Sh9Rgb>) {
    let sh: Vec<Sh9Rgb> = points.iter().map(|p| lit(*p)).collect();
    let t = Tetrahedralization::new(points, 7).unwrap();
    let prov = Provenance {
        seed: 7,
        samples: 1,
        ..Default::default()
    };
    let l = Layout::new(points, &sh, &vec![0.0; points.len()], &t, prov);
    let l = Layout::from_json(&l.to_json()).unwrap();
    l.check_tetrahedra().unwrap();
    (l, t, sh)
}

fn close(a: &Sh9Rgb, b: &Sh9Rgb) -> bool {
    a.coeffs
        .iter()
        .flatten()
        .zip(b.coeffs.iter().flatten())
        .all(|(x, y)| (x - y).abs() <= 1e-5 * (1.0 + x.abs().max(y.abs())))
}

/// Every query gives the tetrahedralization's lighting, walking from the previous answer
/// and from a stale hint alike.
fn agrees(points: &[DVec3], queries: &[DVec3]) {
    let (l, t, sh) = layout(points);
    let s = Sampler::new(&l).unwrap();
    let mut hint = Hint::default();
    let mut t_hint = 0u32;
    for (i, q) in queries.iter().enumerate() {
        let want = t.weights(*q, &mut t_hint);
        let got = s.weights(*q, &mut hint);
        assert_eq!(got.outside, want.outside, "query {i} at {q}");
        let (a, b) = (got.interpolate(&sh), want.interpolate(&sh));
        assert!(close(&a, &b), "query {i} at {q}: {a:?} against {b:?}");
        let mut stale = Hint(i as u32 * 7919);
        assert!(
            close(&s.sh_at(*q, &mut stale), &b),
            "query {i} from a stale hint"
        );
        let e = s.irradiance_at(*q, Vec3::Y, &mut stale);
        assert!(
            (e - b.irradiance(Vec3::Y)).abs().max_element() <= 1e-4 * (1.0 + e.abs().max_element())
        );
    }
}

fn queries(rng: &mut Pcg64Mcg, lo: DVec3, hi: DVec3, n: usize) -> Vec<DVec3> {
    // A quarter beyond the box on every side, to cross the hull.
    let pad = (hi - lo) * 0.25;
    (0..n)
        .map(|_| {
            let u = DVec3::new(rng.random(), rng.random(), rng.random());
            lo - pad + (hi - lo + 2.0 * pad) * u
        })
        .collect()
}

#[test]
fn random_probes_inside_and_outside() {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let points: Vec<DVec3> = (0..300)
        .map(|_| DVec3::new(rng.random(), rng.random(), rng.random()) * 10.0)
        .collect();
    let q = queries(&mut rng, DVec3::ZERO, DVec3::splat(10.0), 3000);
    agrees(&points, &q);
}

#[test]
fn grid_probes_with_queries_on_their_faces() {
    let mut points = Vec::new();
    for z in 0..5 {
        for y in 0..4 {
            for x in 0..6 {
                points.push(DVec3::new(x as f64, y as f64 * 0.5, z as f64));
            }
        }
    }
    let mut rng = Pcg64Mcg::seed_from_u64(4);
    let mut q = queries(&mut rng, DVec3::ZERO, DVec3::new(5.0, 1.5, 4.0), 2000);
    // On vertices, edges and faces of the grid, where cells tie.
    q.extend(points.iter().copied());
    q.extend(points.windows(2).map(|w| (w[0] + w[1]) * 0.5));
    agrees(&points, &q);
}

#[test]
fn degenerate_layouts_are_triangulated_once() {
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let plane: Vec<DVec3> = (0..40)
        .map(|_| DVec3::new(rng.random::<f64>() * 4.0, 1.0, rng.random::<f64>() * 4.0))
        .collect();
    let line: Vec<DVec3> = (0..6).map(|i| DVec3::new(i as f64, 0.0, 0.0)).collect();
    for (name, points) in [
        ("plane", plane),
        ("line", line),
        ("point", vec![DVec3::ONE]),
    ] {
        let (l, _, _) = layout(&points);
        assert_eq!(l.kind.to_string(), name);
        let q = queries(&mut rng, DVec3::ZERO, DVec3::splat(4.0), 300);
        agrees(&points, &q);
    }
}

#[test]
fn a_broken_layout_is_an_error_not_a_panic() {
    let points: Vec<DVec3> = (0..8)
        .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64))
        .collect();
    let (l, _, _) = layout(&points);
    let mut no_hull = l.clone();
    no_hull.hull.clear();
    assert!(Sampler::new(&no_hull).is_err());
    let mut bad_hull = l.clone();
    bad_hull.hull[0] = [0, 1, 99];
    assert!(Sampler::new(&bad_hull).is_err());
    let mut empty = l;
    empty.probes.clear();
    empty.tetrahedra.clear();
    assert!(Sampler::new(&empty).is_err());
}
