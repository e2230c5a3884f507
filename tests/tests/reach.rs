//! Where the player goes (`lpnn_core::reach`): the walkable band, region meshes (closed and
//! open), the unreachable class, evaluation points inside the region, and bad regions.

mod common;

use common::write;
use glam::{DVec3, Vec3};
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::backend::open::Choice;
use lpnn_bake::chain::{ChainError, ChainSettings, bake_candidates};
use lpnn_bake::job::level::{LevelError, SceneSource};
use lpnn_bake::job::{BakeJob, JobTarget, bake_layout};
use lpnn_bake::scene::RegionError;
use lpnn_core::candidates::{CandidateClass, Density};
use lpnn_core::progress::Progress;
use lpnn_core::reach::{Band, Reach};
use lpnn_tests::{Gltf, levels, levels::MeshData};
use serde_json::json;

/// A closed 8 x 8 x 8 m hall (faces inward) lit by a point light, with a 2 x 2 x 2 m box zone
/// node named `Zone` at (−2, 1, 0) (its own mesh, faces outward) when `zone`.
fn hall(zone: bool) -> Gltf {
    let mut g = Gltf::new();
    let white = g.material([0.6; 3], [0.0; 3], None, false);
    let mut room = MeshData::default();
    room.cuboid(
        Vec3::new(-4.0, 0.0, -4.0),
        Vec3::new(4.0, 8.0, 4.0),
        true,
        4,
    );
    room.add_to(&mut g, white);
    if zone {
        let mut z = MeshData::default();
        z.cuboid(
            Vec3::new(-3.0, 0.0, -1.0),
            Vec3::new(-1.0, 2.0, 1.0),
            false,
            2,
        );
        z.add_named(&mut g, white, "Zone");
    }
    g.light(
        json!({"type": "point", "intensity": 300.0}),
        json!({"translation": [0.3, 3.0, 0.2]}),
    );
    g
}

fn load(
    path: &std::path::Path,
    region: Option<&str>,
) -> Result<lpnn_bake::job::level::Level, LevelError> {
    SceneSource {
        region: region.map(str::to_string),
        ..SceneSource::new(path)
    }
    .load(Choice::Cpu, &Progress::quiet())
}

/// The candidates of `level` under `reach`, baked on the CPU at [`chain`]'s settings.
fn candidates(
    level: &lpnn_bake::job::level::Level,
    reach: Reach,
) -> Result<lpnn_bake::chain::CandidateSet, ChainError> {
    bake_candidates(
        &level.tracer(),
        &CpuBackend,
        &chain(reach),
        &Progress::quiet(),
    )
}

fn chain(reach: Reach) -> ChainSettings {
    let mut c = ChainSettings {
        density: Density::Spacing(0.5),
        reach,
        ..ChainSettings::default()
    };
    c.radiance.samples = 16;
    c
}

#[test]
fn walkable_keeps_the_cells_that_meet_the_band_and_bakes_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let level = load(&write(dir.path(), "hall.glb", &hall(false)), None).unwrap();
    let tracer = level.tracer();
    let q = Progress::quiet();
    let volume = bake_candidates(&tracer, &CpuBackend, &chain(Reach::Volume), &q).unwrap();
    let band = Band {
        low: 0.1,
        high: 2.0,
    };
    let walk = bake_candidates(&tracer, &CpuBackend, &chain(Reach::Walkable(band)), &q).unwrap();
    assert_eq!(volume.counts.unreachable, 0);
    assert_eq!(volume.counts.total, walk.counts.total);
    assert_eq!(
        walk.counts.free + walk.counts.unreachable,
        volume.counts.free,
        "only free candidates become unreachable"
    );
    // Lattice heights 0.25, 0.75, ... 7.75 m above the floor: the band (to 2 m) holds four
    // layers, and the layer at 2.25 m is kept too, its cell reaching down to 2 m; the cell of
    // the layer at 2.75 m starts at 2.5 m.
    for i in 0..walk.classes.len() {
        let y = walk.world_position(i).y;
        let class = walk.classes[i];
        if volume.classes[i] != CandidateClass::Free {
            assert_eq!(class, volume.classes[i]);
            continue;
        }
        let want = if y <= band.high as f64 + 0.25 + 1e-6 {
            CandidateClass::Free
        } else {
            CandidateClass::Unreachable
        };
        assert_eq!(class, want, "candidate {i} at {y} m");
        if class == CandidateClass::Free {
            assert_eq!(walk.sh[i], volume.sh[i], "the same bake where kept");
        } else {
            assert!(
                walk.sh[i].coeffs.iter().flatten().all(|c| *c == 0.0),
                "not baked"
            );
        }
    }
    assert!(walk.counts.unreachable > 2 * walk.counts.free);
}

#[test]
fn the_layout_records_its_reach_and_its_error_is_measured_in_the_band() {
    let dir = tempfile::tempdir().unwrap();
    let level = load(&write(dir.path(), "hall.glb", &hall(false)), None).unwrap();
    let tracer = level.tracer();
    let band = Band {
        low: 0.5,
        high: 1.5,
    };
    let mut job = BakeJob {
        target: JobTarget::Rt(0.5),
        ..BakeJob::default()
    }
    .with_probe_samples(16);
    job.chain = ChainSettings {
        reach: Reach::Walkable(band),
        ..chain(Reach::Volume)
    };
    job.eval.eps = 40;
    let m = lpnn_core::placement::Uniform;
    let out = bake_layout(&tracer, &CpuBackend, &job, &m, &Progress::quiet()).unwrap();
    let p = &out.layout.provenance;
    let r = p.reach.as_ref().expect("recorded");
    assert_eq!(r.reach, Reach::Walkable(band));
    assert!(r.unreachable_candidates > 0);
    assert_eq!(p.free_candidates + r.unreachable_candidates, p.candidates);
    // Every probe within half a cell of the band, and the report made at points inside it:
    // the probes' heights say where the placement was; the EPs are checked through the
    // library.
    for probe in &out.layout.probes {
        let y = probe.position[1];
        assert!(y <= band.high as f64 + 0.25 + 1e-6, "probe at {y}");
    }
    let json = out.layout.to_json();
    let back = lpnn_core::layout::Layout::from_json(&json).unwrap();
    assert_eq!(back.provenance.reach, p.reach);
    // EPs of the same settings: all in the band (the floor is y = 0 everywhere).
    let settings = lpnn_bake::job::eval_points::EvalSettings {
        eps: 40,
        reach: Reach::Walkable(band),
        ..lpnn_bake::job::eval_points::EvalSettings::for_probes(16)
    };
    let s = &level.scene;
    let (lo, hi) = (s.to_world(s.bounds_min), s.to_world(s.bounds_max));
    let eps = lpnn_bake::job::eval_points::bake_eval_points(
        &tracer,
        &CpuBackend,
        lo,
        hi,
        &settings,
        &Progress::quiet(),
    )
    .unwrap();
    assert_eq!(eps.positions.len(), 40);
    for e in &eps.positions {
        assert!(
            (band.low as f64..=band.high as f64).contains(&e.y),
            "EP at {e}"
        );
    }
}

#[test]
fn a_closed_region_mesh_marks_its_inside_and_is_not_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "zone.glb", &hall(true));
    let plain = load(&path, None).unwrap();
    let level = load(&path, Some("Zone")).unwrap();
    let region = level.scene.region.as_ref().unwrap();
    assert!(region.closed);
    assert_eq!(region.triangles.len(), 6 * 2 * 4);
    assert_eq!(
        level.scene.positions.len() + region.triangles.len(),
        plain.scene.positions.len()
    );
    let set = candidates(&level, Reach::Mesh(Band::default())).unwrap();
    // Inside the zone, or their cell meets it: within half a cell (0.25 m) of it.
    let (lo, hi) = (
        DVec3::new(-3.25, -0.25, -1.25),
        DVec3::new(-0.75, 2.25, 1.25),
    );
    for i in set.free() {
        let p = set.world_position(i);
        assert!(p.cmpge(lo).all() && p.cmple(hi).all(), "{p} kept");
    }
    // The zone's inside: 4 x 4 x 4 candidates, all kept (the zone is not geometry, so none of
    // them is inside anything).
    let inside = (0..set.classes.len())
        .filter(|i| {
            let p = set.world_position(*i);
            p.cmpgt(DVec3::new(-3.0, 0.0, -1.0)).all() && p.cmplt(DVec3::new(-1.0, 2.0, 1.0)).all()
        })
        .collect::<Vec<_>>();
    assert_eq!(inside.len(), 64);
    assert!(
        inside
            .iter()
            .all(|i| set.classes[*i] == CandidateClass::Free)
    );
}

#[test]
fn an_open_navigation_mesh_marks_the_band_above_it_on_every_storey() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "storeys.glb", &levels::storeys(2, 3.0, 2, true));
    let level = load(&path, Some("NavMesh")).unwrap();
    assert!(!level.scene.region.as_ref().unwrap().closed);
    let set = candidates(&level, Reach::Mesh(Band::default())).unwrap();
    assert!(set.counts.unreachable > 0);
    // Storeys of 3 m with floors at 0 and 3 m: every kept candidate lies within the band (to
    // 2.52 m above a floor) or half a cell past it.
    for i in set.free() {
        let y = set.world_position(i).y;
        let above = if y >= 3.0 { y - 3.0 } else { y };
        assert!(above <= 2.52 + 0.25 + 1e-6, "candidate at {y} m");
    }
    let upper = set
        .free()
        .iter()
        .filter(|i| set.world_position(**i).y > 3.0)
        .count();
    assert!(upper > 0, "the upper storey is reached");
}

#[test]
fn bad_regions_are_clear_errors_before_any_bake() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "zone.glb", &hall(true));
    let e = load(&path, Some("Nav")).err().unwrap();
    let msg = e.to_string();
    assert!(
        matches!(e, LevelError::Region(RegionError::Missing { .. })) && msg.contains("\"Zone\""),
        "{msg}"
    );
    assert!(msg.contains("zone.glb"), "{msg}");
    // A named node without a mesh (a light's node).
    let mut g = hall(false);
    let n = g.node(json!({"name": "Empty"}));
    g.root(n);
    let e = load(&write(dir.path(), "empty.glb", &g), Some("Empty"))
        .err()
        .unwrap();
    assert!(
        matches!(e, LevelError::Region(RegionError::NotAMesh { .. })),
        "{e}"
    );
    // A mesh of lines only: no triangles.
    let mut g = hall(false);
    let m = g.mesh(&[[0.0; 3], [1.0, 0.0, 0.0]], None, None, 1);
    let n = g.node(json!({"name": "Lines", "mesh": m}));
    g.root(n);
    let e = load(&write(dir.path(), "lines.glb", &g), Some("Lines"))
        .err()
        .unwrap();
    assert!(
        matches!(e, LevelError::Region(RegionError::Empty { .. })),
        "{e}"
    );

    // A mesh reach without a region mesh, and bands that cannot be.
    let level = load(&path, None).unwrap();
    let e = candidates(&level, Reach::Mesh(Band::default()))
        .err()
        .unwrap();
    assert!(matches!(e, ChainError::Reach(_)), "{e}");
    for band in [
        Band {
            low: 2.0,
            high: 1.0,
        },
        Band {
            low: f32::NAN,
            high: 1.0,
        },
        Band {
            low: 0.0,
            high: f32::INFINITY,
        },
    ] {
        let c = chain(Reach::Walkable(band));
        assert!(matches!(c.check(), Err(ChainError::Reach(_))), "{band:?}");
    }

    // No surface faces up: a ceiling alone, lit from below.
    let mut g = Gltf::new();
    let m = g.material([0.5; 3], [0.0; 3], None, false);
    let mut ceiling = MeshData::default();
    ceiling.quad(
        Vec3::new(-2.0, 2.0, -2.0),
        Vec3::new(4.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 4.0),
        2,
        2,
    );
    ceiling.add_to(&mut g, m);
    g.light(
        json!({"type": "point", "intensity": 10.0}),
        json!({"translation": [0.0, 1.0, 0.0]}),
    );
    let level = load(&write(dir.path(), "ceiling.glb", &g), None).unwrap();
    let e = candidates(&level, Reach::Walkable(Band::default()))
        .err()
        .unwrap();
    assert!(e.to_string().contains("reach"), "{e}");
    let why = std::error::Error::source(&e).unwrap().to_string();
    assert!(
        why.contains("no surface faces up") && why.contains("ceiling.glb"),
        "{why}"
    );
}

/// `m`'s layouts of the small thin-walled level (two differently lit rooms) at a twelfth of
/// its candidates, one per leak weight of `weights`, all from one bake and measured at the same
/// `eps` EPs: each layout's kept candidates and mean hidden weight.
fn placed_through_thin_walls(
    m: &dyn lpnn_core::placement::PlacementMethod,
    eps: usize,
    weights: &[f64],
) -> Vec<(Vec<u32>, f64)> {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "thin.glb", &levels::thin_walls(2, 0.1, 3.0, 2));
    let level = load(&path, None).unwrap();
    let tracer = level.tracer();
    let mut job = BakeJob::default().with_probe_samples(64);
    job.chain.density = Density::Spacing(0.6);
    job.eval.eps = eps;
    let needs = lpnn_bake::job::needs_of(&[m], JobTarget::Budget(8));
    let q = Progress::quiet();
    let mut p = lpnn_bake::job::prepare(&tracer, &CpuBackend, &job, needs, &q).unwrap();
    let target = JobTarget::Budget(p.positions.len() / 12);
    weights
        .iter()
        .map(|w| {
            p.leak_weight = *w;
            let out = lpnn_bake::job::place(&tracer, &p, m, target, Default::default(), 0).unwrap();
            (
                out.placement.kept,
                out.report.unwrap().leaks.unwrap().mean_share,
            )
        })
        .collect()
}

/// Greedy pricing leaks ([`lpnn_core::placement::Leak`]) reads less light through the thin
/// walls of two differently lit rooms than greedy on its cost alone, at the same count and
/// the same EPs, and weight 0 is greedy as it was.
#[test]
fn pricing_leaks_lowers_the_hidden_weight_through_thin_walls() {
    let greedy = lpnn_core::placement::greedy::Greedy;
    let placed = placed_through_thin_walls(&greedy, 128, &[0.0, 0.0, 1.0]);
    let [(plain, plain_hidden), (again, _), (priced, priced_hidden)] = &placed[..] else {
        unreachable!("three weights")
    };
    assert_eq!(again, plain, "weight 0 is the plain cost");
    assert_ne!(priced, plain);
    assert!(
        *priced_hidden < 0.9 * plain_hidden,
        "hidden weight {priced_hidden} priced, {plain_hidden} not"
    );
}

/// lpnn's polish pricing leaks, with the points beside the walls as EPs
/// ([`lpnn_core::placement::polish::wall_points`]), reads less light through thin walls than
/// the polish on its cost alone, at the same count and EPs.
#[test]
fn the_polish_pricing_leaks_lowers_the_hidden_weight_through_thin_walls() {
    let lpnn = lpnn_score::Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2).unwrap();
    let placed = placed_through_thin_walls(&lpnn, 256, &[0.0, 1.0]);
    let [(plain, plain_hidden), (priced, priced_hidden)] = &placed[..] else {
        unreachable!("two weights")
    };
    assert_ne!(priced, plain);
    assert!(
        *priced_hidden < 0.75 * plain_hidden,
        "hidden weight {priced_hidden} priced, {plain_hidden} not"
    );
}
