//! The tetrahedralization on the inputs that break engines: regular grids, duplicates,
//! cospherical and near-degenerate sets, far offsets, tiny scales, and the degenerate cases.

use glam::DVec3;
use lpnn_core::tetra::{Kind, Tetrahedralization, Weights};
use proptest::prelude::*;

fn grid(nx: usize, ny: usize, nz: usize) -> Vec<DVec3> {
    let mut v = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                v.push(DVec3::new(x as f64, y as f64, z as f64));
            }
        }
    }
    v
}

fn check_valid(t: &Tetrahedralization, global: bool) {
    if let Kind::Volume(d) = &t.kind {
        d.validate(global).unwrap_or_else(|e| panic!("{e}"));
    }
}

/// Reconstructs Σ w_i p_i.
fn reconstruct(points: &[DVec3], w: &Weights) -> DVec3 {
    (0..4)
        .map(|k| points[w.indices[k] as usize] * w.weights[k])
        .sum()
}

fn check_weights(points: &[DVec3], w: &Weights) {
    let s: f64 = w.weights.iter().sum();
    assert!((s - 1.0).abs() < 1e-12, "weights sum to {s}");
    assert!(w.weights.iter().all(|x| *x >= 0.0), "{w:?}");
    for i in w.indices {
        assert!((i as usize) < points.len());
    }
}

/// Inside the hull a linear function is reproduced exactly (to rounding).
fn check_linear(points: &[DVec3], t: &Tetrahedralization, queries: &[DVec3], scale: f64) {
    let f = |p: DVec3| 0.3 * p.x - 1.7 * p.y + 2.1 * p.z + 5.0;
    let values: Vec<f64> = points.iter().map(|p| f(*p)).collect();
    let mut hint = 0;
    for q in queries {
        let w = t.weights(*q, &mut hint);
        check_weights(points, &w);
        if !w.outside {
            let v: f64 = (0..4)
                .map(|k| values[w.indices[k] as usize] * w.weights[k])
                .sum();
            assert!(
                (v - f(*q)).abs() < 1e-7 * (1.0 + f(*q).abs()) * scale.max(1.0),
                "{v} vs {} at {q}",
                f(*q)
            );
            assert!(
                (reconstruct(points, &w) - *q).length() < 1e-7 * scale,
                "weights reproduce the position"
            );
        }
    }
}

#[test]
fn regular_grids_from_3_to_20() {
    for n in [3usize, 4, 6, 10, 20] {
        let p = grid(n, n, n);
        let t = Tetrahedralization::new(&p, 1).unwrap();
        check_valid(&t, n <= 6);
        // (n-1)^3 cubes, each split into at least 5 tetrahedra.
        assert!(
            t.tetrahedron_count() >= 5 * (n - 1).pow(3),
            "{n}: {}",
            t.tetrahedron_count()
        );
        let q: Vec<DVec3> = (0..200)
            .map(|i| {
                DVec3::new(
                    (i % 7) as f64 * 0.37,
                    (i % 11) as f64 * 0.29,
                    (i % 13) as f64 * 0.31,
                ) * (n as f64 - 1.0)
                    / 3.5
            })
            .collect();
        check_linear(&p, &t, &q, n as f64);
    }
    // Anisotropic grids and a single layer (coplanar).
    let t = Tetrahedralization::new(&grid(5, 2, 3), 2).unwrap();
    check_valid(&t, true);
    assert!(matches!(
        Tetrahedralization::new(&grid(5, 4, 1), 2).unwrap().kind,
        Kind::Plane(_)
    ));
    assert!(matches!(
        Tetrahedralization::new(&grid(5, 1, 1), 2).unwrap().kind,
        Kind::Line { .. }
    ));
}

#[test]
fn grid_with_duplicates_merges_and_reports() {
    let mut p = grid(4, 4, 4);
    p.push(p[5]);
    p.push(p[5]);
    p.push(p[63]);
    let t = Tetrahedralization::new(&p, 3).unwrap();
    assert_eq!(t.duplicates, vec![(64, 5), (65, 5), (66, 63)]);
    assert_eq!(t.unique.len(), 64);
    check_valid(&t, true);
    let mut hint = 0;
    let w = t.weights(p[5], &mut hint);
    assert_eq!(
        w.indices[w.weights.iter().position(|x| *x == 1.0).unwrap()],
        5,
        "the kept index answers"
    );
}

#[test]
fn cospherical_points() {
    // Every integer point with x² + y² + z² = 50: exactly cospherical, plus the centre.
    let mut p = Vec::new();
    for x in -7i32..=7 {
        for y in -7i32..=7 {
            for z in -7i32..=7 {
                if x * x + y * y + z * z == 50 {
                    p.push(DVec3::new(x as f64, y as f64, z as f64));
                }
            }
        }
    }
    assert!(p.len() > 50);
    let t = Tetrahedralization::new(&p, 4).unwrap();
    check_valid(&t, true);
    p.push(DVec3::ZERO);
    let t = Tetrahedralization::new(&p, 4).unwrap();
    check_valid(&t, true);
}

#[test]
fn jittered_grid_slivers_offsets_and_scales() {
    for (offset, scale, jitter) in [
        (0.0, 1.0, 1e-12),
        (1e6, 1.0, 0.0),
        (1e6, 1.0, 1e-9),
        (0.0, 1e-6, 0.0),
        (0.0, 1e-6, 1e-18),
        (-3e5, 1e3, 0.0),
    ] {
        let mut s = 7u64;
        let mut r = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let p: Vec<DVec3> = grid(6, 6, 6)
            .into_iter()
            .map(|g| DVec3::splat(offset) + g * scale + DVec3::new(r(), r(), r()) * jitter)
            .collect();
        let t = Tetrahedralization::new(&p, 5).unwrap();
        check_valid(&t, true);
        let q: Vec<DVec3> = (0..100)
            .map(|i| {
                DVec3::splat(offset)
                    + DVec3::new(
                        (i % 5) as f64 + 0.3,
                        (i % 3) as f64 + 0.6,
                        (i % 4) as f64 + 0.45,
                    ) * scale
            })
            .collect();
        check_linear(&p, &t, &q, scale);
    }
}

#[test]
fn small_and_degenerate_sets() {
    assert!(Tetrahedralization::new(&[], 0).is_err());
    assert!(Tetrahedralization::new(&[DVec3::new(f64::NAN, 0.0, 0.0)], 0).is_err());
    let one = Tetrahedralization::new(&[DVec3::ONE], 0).unwrap();
    assert!(matches!(one.kind, Kind::Point));
    let mut h = 0;
    assert_eq!(
        one.weights(DVec3::new(9.0, 9.0, 9.0), &mut h).weights[0],
        1.0
    );
    let two = [DVec3::ZERO, DVec3::new(2.0, 0.0, 0.0)];
    let t = Tetrahedralization::new(&two, 0).unwrap();
    let w = t.weights(DVec3::new(0.5, 3.0, 0.0), &mut h);
    assert_eq!(
        (w.indices[0], w.weights[0], w.indices[1], w.weights[1]),
        (0, 0.75, 1, 0.25)
    );
    assert!(t.weights(DVec3::new(-1.0, 0.0, 0.0), &mut h).outside);
    let tri = [DVec3::ZERO, DVec3::X, DVec3::Y];
    let t = Tetrahedralization::new(&tri, 0).unwrap();
    assert!(matches!(t.kind, Kind::Plane(_)));
    let w = t.weights(DVec3::new(0.25, 0.25, 7.0), &mut h);
    assert!(!w.outside);
    assert!(
        (reconstruct(&tri, &w) - DVec3::new(0.25, 0.25, 0.0)).length() < 1e-12,
        "projected onto the plane"
    );
    let tet = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
    let t = Tetrahedralization::new(&tet, 0).unwrap();
    assert_eq!(t.tetrahedron_count(), 1);
    check_valid(&t, true);
    // Collinear with duplicates, unsorted.
    let line = [
        DVec3::splat(3.0),
        DVec3::ZERO,
        DVec3::splat(1.0),
        DVec3::splat(1.0),
    ];
    let t = Tetrahedralization::new(&line, 0).unwrap();
    assert!(matches!(t.kind, Kind::Line { .. }));
    assert_eq!(t.duplicates, vec![(3, 2)]);
    let w = t.weights(DVec3::splat(2.0), &mut h);
    assert!((reconstruct(&line, &w) - DVec3::splat(2.0)).length() < 1e-12);
}

#[test]
fn tilted_coplanar_grid() {
    // Exactly coplanar: integer combinations of two integer vectors.
    let (u, v) = (DVec3::new(1.0, 2.0, 3.0), DVec3::new(-2.0, 1.0, 1.0));
    let p: Vec<DVec3> = (0..64)
        .map(|i| DVec3::new(5.0, -1.0, 2.0) + u * (i % 8) as f64 + v * (i / 8) as f64)
        .collect();
    let t = Tetrahedralization::new(&p, 0).unwrap();
    assert!(matches!(t.kind, Kind::Plane(_)));
    let q: Vec<DVec3> = (0..50)
        .map(|i| {
            DVec3::new(5.0, -1.0, 2.0) + u * (0.3 + (i % 6) as f64) + v * (0.7 + (i % 5) as f64)
        })
        .collect();
    check_linear(&p, &t, &q, 10.0);
}

#[test]
fn queries_on_vertices_edges_faces_and_continuity() {
    let p = grid(4, 4, 4);
    let t = Tetrahedralization::new(&p, 9).unwrap();
    let Kind::Volume(d) = &t.kind else {
        panic!("volume")
    };
    let mut hint = 0;
    for (ci, c) in d.finite_cells().take(40) {
        let v = c.vertices.map(|i| p[i as usize]);
        let w = t.weights(v[0], &mut hint);
        assert!(
            w.weights
                .iter()
                .zip(w.indices)
                .any(|(x, i)| (*x - 1.0).abs() < 1e-12 && i == c.vertices[0]),
            "on a vertex"
        );
        let mid = (v[0] + v[1]) * 0.5;
        let w = t.weights(mid, &mut hint);
        assert!((reconstruct(&p, &w) - mid).length() < 1e-12, "on an edge");
        let fc = (v[0] + v[1] + v[2]) / 3.0;
        let w = t.weights(fc, &mut hint);
        assert!((reconstruct(&p, &w) - fc).length() < 1e-12, "on a face");
        // Continuity across each interior face: both sides agree to O(delta).
        for k in 0..4 {
            let n = c.neighbors[k] as usize;
            if d.cells[n].is_infinite() {
                continue;
            }
            let f: Vec<DVec3> = (0..4).filter(|i| *i != k).map(|i| v[i]).collect();
            let centre = (f[0] + f[1] + f[2]) / 3.0;
            let normal = (f[1] - f[0]).cross(f[2] - f[0]).normalize();
            let mut field = |q: DVec3| {
                let w = t.weights(q, &mut hint);
                (0..4)
                    .map(|j| (w.indices[j] as f64).sin() * w.weights[j])
                    .sum::<f64>()
            };
            let (a, b) = (field(centre + normal * 1e-9), field(centre - normal * 1e-9));
            assert!((a - b).abs() < 1e-6, "cell {ci} face {k}: {a} vs {b}");
        }
    }
}

#[test]
fn outside_queries_take_the_nearest_hull_point() {
    let mut s = 3u64;
    let mut r = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let p: Vec<DVec3> = (0..200).map(|_| DVec3::new(r(), r(), r())).collect();
    let t = Tetrahedralization::new(&p, 1).unwrap();
    let Kind::Volume(d) = &t.kind else {
        panic!("volume")
    };
    let hull: Vec<[DVec3; 3]> = d
        .cells
        .iter()
        .filter(|c| c.is_infinite())
        .map(|c| {
            let f: Vec<DVec3> = c
                .vertices
                .iter()
                .filter(|v| **v != lpnn_core::tetra::delaunay3::INFINITE)
                .map(|v| p[*v as usize])
                .collect();
            [f[0], f[1], f[2]]
        })
        .collect();
    let mut hint = 0;
    for _ in 0..300 {
        let q = DVec3::new(r(), r(), r()) * 4.0 - DVec3::splat(1.5);
        let w = t.weights(q, &mut hint);
        check_weights(&p, &w);
        if !w.outside {
            continue;
        }
        let got = (reconstruct(&p, &w) - q).length();
        // Brute force: the distance to the nearest hull triangle (sampled finely).
        let best = hull
            .iter()
            .map(|f| {
                let mut m = f64::INFINITY;
                for i in 0..=40 {
                    for j in 0..=(40 - i) {
                        let (a, b) = (i as f64 / 40.0, j as f64 / 40.0);
                        m = m.min((f[0] * (1.0 - a - b) + f[1] * a + f[2] * b - q).length());
                    }
                }
                m
            })
            .fold(f64::INFINITY, f64::min);
        assert!(got <= best + 1e-9, "{got} vs nearest {best}");
    }
}

#[test]
fn batch_weights_match_single_queries() {
    let p = grid(5, 5, 5);
    let t = Tetrahedralization::new(&p, 2).unwrap();
    let q: Vec<DVec3> = (0..3000)
        .map(|i| {
            DVec3::new(
                (i % 17) as f64 * 0.3 - 0.5,
                (i % 13) as f64 * 0.35,
                (i % 11) as f64 * 0.41,
            )
        })
        .collect();
    let batch = t.weights_batch(&q);
    let mut hint = 0;
    for (qi, w) in q.iter().zip(&batch) {
        let s = t.weights(*qi, &mut hint);
        assert!((reconstruct(&p, w) - reconstruct(&p, &s)).length() < 1e-9);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn random_points_give_valid_delaunay(points in prop::collection::vec((-1e3f64..1e3, -1e3f64..1e3, -1e3f64..1e3), 1..120), seed in 0u64..1000) {
        let p: Vec<DVec3> = points.iter().map(|(x, y, z)| DVec3::new(*x, *y, *z)).collect();
        let t = Tetrahedralization::new(&p, seed).unwrap();
        check_valid(&t, true);
        let q: Vec<DVec3> = p.iter().zip(p.iter().rev()).map(|(a, b)| (*a + *b) * 0.5).collect();
        check_linear(&p, &t, &q, 1e3);
    }

    #[test]
    fn random_grid_subsets_with_duplicates(mask in prop::collection::vec(0u8..4, 64), seed in 0u64..1000) {
        // Subsets of a 4x4x4 grid (cospherical everywhere), some points twice.
        let g = grid(4, 4, 4);
        let mut p = Vec::new();
        for (i, m) in mask.iter().enumerate() {
            for _ in 0..*m { p.push(g[i]); }
        }
        prop_assume!(!p.is_empty());
        let t = Tetrahedralization::new(&p, seed).unwrap();
        check_valid(&t, true);
        let q: Vec<DVec3> = (0..30).map(|i| DVec3::new((i % 4) as f64 * 0.9, (i % 3) as f64 * 1.2, (i % 5) as f64 * 0.7)).collect();
        check_linear(&p, &t, &q, 4.0);
    }

    #[test]
    fn points_on_a_sphere(n in 4usize..80, seed in 0u64..1000) {
        let p: Vec<DVec3> = (0..n).map(|i| DVec3::from_array(lpnn_core::sphere::fibonacci_point(i, n).as_dvec3().to_array()) * 10.0).collect();
        let t = Tetrahedralization::new(&p, seed).unwrap();
        check_valid(&t, true);
    }
}
