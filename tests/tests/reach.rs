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
use lpnn_core::candidates::{CandidateClass, Density, SurfaceFaces, SurfaceRecord};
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

/// The small thin-walled level: two differently lit 3 m rooms, 0.1 m walls.
fn small_thin_walls() -> lpnn_bake::job::level::Level {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "thin.glb", &levels::thin_walls(2, 0.1, 3.0, 2));
    load(&path, None).unwrap()
}

/// Its bake: a 0.6 m lattice, 64 directions, `eps` EPs.
fn thin_walls_job(eps: usize) -> BakeJob {
    let mut job = BakeJob::default().with_probe_samples(64);
    job.chain.density = Density::Spacing(0.6);
    job.eval.eps = eps;
    job
}

/// `m`'s layouts of the small thin-walled level (two differently lit rooms) at a twelfth of
/// its candidates, one per leak weight of `weights`, all from one bake and measured at the same
/// `eps` EPs: each layout's kept candidates and mean hidden weight.
fn placed_through_thin_walls(
    m: &dyn lpnn_core::placement::PlacementMethod,
    eps: usize,
    weights: &[f64],
) -> Vec<(Vec<u32>, f64)> {
    let level = small_thin_walls();
    let tracer = level.tracer();
    let job = thin_walls_job(eps);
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

/// The small thin-walled level baked on the lattice alone, with candidates beside every
/// surface (`ChainSettings::surface`) and beside floors and ceilings alone, measured at the
/// same EPs.
fn thin_walls_with_and_without_surface() -> (
    lpnn_bake::job::level::Level,
    lpnn_bake::job::Prepared<'static>,
    lpnn_bake::job::Prepared<'static>,
    lpnn_bake::job::Prepared<'static>,
) {
    let level = small_thin_walls();
    let mut job = thin_walls_job(256);
    // Greedy's needs, and lpnn's features.
    let needs = lpnn_core::placement::Needs {
        features: true,
        ..lpnn_bake::job::needs_of(
            &[&lpnn_core::placement::greedy::Greedy],
            JobTarget::Budget(8),
        )
    };
    let q = Progress::quiet();
    let (lattice, beside, floors) = {
        let tracer = level.tracer();
        let lattice = lpnn_bake::job::prepare(&tracer, &CpuBackend, &job, needs, &q).unwrap();
        let mut with = |faces| {
            job.chain.surface = Some(faces);
            let mut p = lpnn_bake::job::prepare(&tracer, &CpuBackend, &job, needs, &q).unwrap();
            p.eval = lattice.eval.clone();
            p
        };
        let beside = with(SurfaceFaces::All);
        let floors = with(SurfaceFaces::Floors);
        (lattice, beside, floors)
    };
    (level, lattice, beside, floors)
}

/// How many pairs of `twins` (`PlacementInput::twins`) `kept` splits: one member kept, the
/// other not.
fn split_pairs(twins: &[u32], kept: &[u32]) -> usize {
    let on: std::collections::HashSet<u32> = kept.iter().copied().collect();
    lpnn_core::placement::twin_pairs(twins)
        .filter(|(a, b)| on.contains(&(*a as u32)) != on.contains(&(*b as u32)))
        .count()
}

/// Candidates beside walls that face each other across one are twins
/// (`CandidateSet::surface_twin`), and greedy and the polish keep or drop them together (a
/// pair may split at the count's last removal); without that (`Prepared::twins` off) both
/// split many pairs, and greedy reads more light through the walls.
#[test]
fn twins_across_thin_walls_are_kept_or_dropped_together() {
    let (level, _, beside, _) = thin_walls_with_and_without_surface();
    let tracer = level.tracer();
    let set = &beside.set;
    let pairs = set.surface_twin.iter().filter(|t| t.is_some()).count() / 2;
    assert!(pairs > 20, "{pairs} pairs of {}", set.surface.len());
    let twins = beside.twin_indices(beside.positions.len());
    let split = |kept: &[u32]| split_pairs(&twins, kept);
    let unpaired = lpnn_bake::job::Prepared {
        twins: false,
        ..beside.clone()
    };
    assert!(unpaired.twin_indices(unpaired.positions.len()).is_empty());
    let greedy = lpnn_core::placement::greedy::Greedy;
    let lpnn = lpnn_score::Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2).unwrap();
    let target = JobTarget::Budget(beside.positions.len() / 12);
    let mut hidden = Vec::new();
    for m in [&greedy as &dyn lpnn_core::placement::PlacementMethod, &lpnn] {
        let place =
            |p| lpnn_bake::job::place(&tracer, p, m, target, Default::default(), 0).unwrap();
        let (together, apart) = (place(&beside), place(&unpaired));
        assert!(split(&together.placement.kept) <= 1, "{}", m.name());
        let leaks =
            |o: &lpnn_bake::job::BakeOutput| o.report.as_ref().unwrap().leaks.unwrap().mean_share;
        hidden.push((
            leaks(&together),
            leaks(&apart),
            split(&apart.placement.kept),
        ));
    }
    // The polish's EPs are the candidates themselves, and a wall candidate whose twin is gone
    // reads the far side at its own point: here it splits none on its own.
    let (together, apart, split_apart) = hidden[0];
    assert!(
        split_apart > 3,
        "greedy split {split_apart} pairs on its own"
    );
    assert!(
        together < 0.9 * apart,
        "greedy: hidden weight {together} with twins, {apart} without"
    );
}

/// With `BakeJob::lattice_twins`, lattice neighbours with a wall between them are twins
/// (`Prepared::lattice_twins`: one spacing apart along one axis, the segment between them
/// blocked); greedy keeps or drops them together and reads less light through the thin walls
/// than without them, at the same count and EPs. Off by default.
#[test]
fn lattice_neighbours_across_a_wall_are_twins_when_asked_for() {
    let level = small_thin_walls();
    let tracer = level.tracer();
    let greedy = lpnn_core::placement::greedy::Greedy;
    let needs = lpnn_bake::job::needs_of(&[&greedy], JobTarget::Budget(8));
    let q = Progress::quiet();
    let job = thin_walls_job(256);
    assert!(!job.lattice_twins);
    let plain = lpnn_bake::job::prepare(&tracer, &CpuBackend, &job, needs, &q).unwrap();
    assert!(plain.lattice_twins.is_none());
    let job = BakeJob {
        lattice_twins: true,
        ..job
    };
    let mut paired = lpnn_bake::job::prepare(&tracer, &CpuBackend, &job, needs, &q).unwrap();
    paired.eval = plain.eval.clone();
    let twins = paired.lattice_twins.as_ref().expect("asked for");
    let pairs: Vec<(usize, usize)> = lpnn_core::placement::twin_pairs(twins).collect();
    assert!(pairs.len() > 20, "{} pairs", pairs.len());
    let spacing = paired.set.lattice.spacing as f64;
    for (a, b) in &pairs {
        assert_eq!(twins[*b] as usize, *a, "one to one");
        let d = paired.positions[*b] - paired.positions[*a];
        let along = d.abs().max_element();
        assert!(
            (along - spacing).abs() < 1e-4 && (d.length() - along).abs() < 1e-4,
            "{d}"
        );
        assert!(lpnn_bake::job::eval_points::blocked(
            &tracer,
            paired.positions[*a],
            paired.positions[*b]
        ));
    }
    let target = JobTarget::Budget(plain.positions.len() / 12);
    let place =
        |p| lpnn_bake::job::place(&tracer, p, &greedy, target, Default::default(), 0).unwrap();
    let (together, apart) = (place(&paired), place(&plain));
    let split = split_pairs(twins, &together.placement.kept);
    assert!(split <= 1, "{split} pairs split");
    // The layout counts the pairs, as the schema allows; without them it says nothing.
    let layout = &together.layout;
    assert_eq!(layout.provenance.lattice_twins, Some(pairs.len()));
    assert_eq!(apart.layout.provenance.lattice_twins, None);
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/layout.schema.json")).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&layout.to_json()).unwrap();
    assert!(jsonschema::validator_for(&schema).unwrap().is_valid(&v));
    let leaks =
        |o: &lpnn_bake::job::BakeOutput| o.report.as_ref().unwrap().leaks.unwrap().mean_share;
    let (t, a) = (leaks(&together), leaks(&apart));
    eprintln!("hidden weight {t} with lattice twins, {a} without");
    assert!(
        t < 0.9 * a,
        "hidden weight {t} with lattice twins, {a} without"
    );
}

/// Candidates beside surfaces stand in free space, an eighth of a spacing in front of a wall,
/// floor or ceiling along a lattice axis, and keeping every candidate with them reads less
/// light through the thin walls (0.58x) and errs less (0.91x) than every lattice candidate
/// alone; beside floors and ceilings alone they are those of `All` that face ±Y;
/// uniform is offered the lattice's alone; the layout counts them; a tiled bake refuses them.
#[test]
fn surface_candidates_stand_before_walls_and_cut_the_light_read_through_them() {
    let (level, lattice, beside, floors) = thin_walls_with_and_without_surface();
    let tracer = level.tracer();
    let set = &beside.set;
    let n = lattice.positions.len();
    assert_eq!(beside.free.len(), n, "the same lattice candidates");
    assert_eq!(&beside.positions[..n], &lattice.positions[..]);
    let extra = set.surface.len();
    assert!(extra > n / 4, "{extra} beside surfaces, {n} on the lattice");
    assert_eq!(beside.positions.len(), n + extra);
    let spacing = set.lattice.spacing;
    let eps = tracer.bvh.epsilon();
    let classify = lpnn_bake::chain::classify::ClassifySettings::default();
    for (j, q) in set.surface.iter().enumerate() {
        let d = lpnn_bake::chain::surface::DIRECTIONS[q.dir as usize];
        let standoff = lpnn_bake::chain::surface::STANDOFF * spacing;
        use lpnn_core::ray::RayQuery;
        let hit = tracer
            .bvh
            .closest_hit(q.position, d, 2.0 * standoff)
            .expect("a surface ahead");
        assert!(
            (hit.t - standoff).abs() < 4.0 * eps + 1e-4,
            "{j}: {q:?} {hit:?}"
        );
        assert!(hit.front_face);
        assert_eq!(
            lpnn_bake::chain::classify::classify_point(tracer.bvh, q.position, &classify, j as u64),
            CandidateClass::Free,
            "{q:?}"
        );
    }
    let dense = lpnn_core::placement::Dense;
    let all = |p: &lpnn_bake::job::Prepared| {
        let out = lpnn_bake::job::place(
            &tracer,
            p,
            &dense,
            JobTarget::Rt(0.0),
            Default::default(),
            0,
        )
        .unwrap();
        let r = out.report.unwrap();
        (r.layout.display_percent, r.leaks.unwrap().mean_share, out)
    };
    let vertical: Vec<_> = set.surface.iter().filter(|q| q.dir / 2 == 1).collect();
    assert!(!vertical.is_empty() && vertical.len() < extra);
    assert_eq!(
        floors.set.surface,
        vertical.into_iter().copied().collect::<Vec<_>>()
    );
    let (plain_error, plain_hidden, _) = all(&lattice);
    let (error, hidden, out) = all(&beside);
    assert!(
        hidden < 0.75 * plain_hidden,
        "hidden weight {hidden} with surface candidates, {plain_hidden} without"
    );
    assert!(
        error < 0.97 * plain_error,
        "display error {error}% with surface candidates, {plain_error}% without"
    );
    assert_eq!(out.layout.probes.len(), n + extra);
    let record = SurfaceRecord {
        faces: SurfaceFaces::All,
        candidates: extra,
    };
    assert_eq!(out.layout.provenance.surface, Some(record));
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/layout.schema.json")).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.layout.to_json()).unwrap();
    assert!(jsonschema::validator_for(&schema).unwrap().is_valid(&v));
    assert_eq!(
        lpnn_core::layout::Layout::read(&out.layout.to_json())
            .unwrap()
            .provenance
            .surface,
        Some(record)
    );
    assert_eq!(lattice_provenance_surface(&lattice, &tracer), None);
    // Uniform works on the lattice's structure: it is offered the lattice's candidates only.
    let uniform = lpnn_bake::job::place(
        &tracer,
        &beside,
        &lpnn_core::placement::Uniform,
        JobTarget::Rt(0.8),
        Default::default(),
        0,
    )
    .unwrap();
    assert!(uniform.placement.kept.iter().all(|i| (*i as usize) < n));
    // A tile's window and surface candidates: refused before any work.
    let mut tiled = beside.chain;
    tiled.window = Some(lpnn_core::candidates::CellBox::whole(set.whole.dims));
    assert!(matches!(tiled.check(), Err(ChainError::SurfaceInTiles)));
    let mut o = lpnn_bake::job::options::BakeOptions::default();
    o.scene.scene = "thin.glb".into();
    o.lattice.surface_candidates = Some(SurfaceFaces::Floors);
    let request = lpnn_bake::tiles::PlanRequest {
        split: lpnn_bake::tiles::Split::Tiles([2, 1, 1]),
        halo: None,
        method: json!({"method": "greedy"}),
        method_inputs: vec![],
    };
    let e = lpnn_bake::tiles::plan(&o, &request, &Progress::quiet()).unwrap_err();
    assert!(e.to_string().contains("--surface-candidates"), "{e}");
}

fn lattice_provenance_surface(
    p: &lpnn_bake::job::Prepared,
    tracer: &lpnn_bake::trace::Tracer,
) -> Option<usize> {
    let out = lpnn_bake::job::place(
        tracer,
        p,
        &lpnn_core::placement::Random,
        JobTarget::Rt(0.5),
        Default::default(),
        0,
    )
    .unwrap();
    out.layout.provenance.surface.map(|r| r.candidates)
}

/// Surface candidates bake the same bits on one thread as on two, lie in the band, and each
/// has a random stream of its own.
#[test]
fn surface_candidates_bake_the_same_bits_on_any_thread_count() {
    let level = small_thin_walls();
    let tracer = level.tracer();
    let mut cs = chain(Reach::Walkable(Band::default()));
    cs.surface = Some(SurfaceFaces::All);
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| bake_candidates(&tracer, &CpuBackend, &cs, &Progress::quiet()).unwrap())
    };
    let (a, b) = (on(1), on(2));
    assert!(!a.surface.is_empty());
    assert_eq!(a.surface, b.surface);
    let bits = |s: &lpnn_bake::chain::CandidateSet| -> Vec<u32> {
        s.surface_lit[0]
            .sh
            .iter()
            .flat_map(|sh| sh.coeffs.iter().flatten().map(|c| c.to_bits()))
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert!(a.surface_lit[0].features.iter().all(|f| f.is_some()));
    // Every surface candidate is in the band, as the lattice's are.
    let region = lpnn_bake::chain::reach::Region::new(
        tracer.scene,
        tracer.bvh,
        Reach::Walkable(Band::default()),
    )
    .unwrap();
    let at: Vec<Vec3> = a.surface.iter().map(|q| q.position).collect();
    assert!(region.candidates(&at, a.lattice.spacing).iter().all(|k| *k));
    let streams: std::collections::HashSet<u64> =
        (0..a.surface.len()).map(|j| a.surface_stream(j)).collect();
    assert_eq!(streams.len(), a.surface.len(), "one stream each");
}

/// Every candidate as the polish's pool (`lpnn_score::PolishPool::All`): the polish decimates
/// all of them (greedy decimation with the candidates as EPs), where the scores' pool, chosen
/// by a model that never saw candidates beside walls, holds too few of those. With candidates
/// before every wall, at a quarter of them, it reads less light through the thin walls than
/// the scored pool at the same EPs, and the layout records its pool.
#[test]
fn the_polish_on_every_candidate_reads_less_light_through_thin_walls() {
    use lpnn_core::placement::{Placement, PlacementError, PlacementInput, Target, finish};
    use lpnn_score::{Lpnn, PolishPool};
    /// The polish called on every candidate directly.
    struct PolishEvery;
    impl lpnn_core::placement::PlacementMethod for PolishEvery {
        fn name(&self) -> &str {
            "polish-every"
        }
        fn place(&self, input: &PlacementInput, t: Target) -> Result<Placement, PlacementError> {
            let Target::Count(k) = t else {
                unreachable!("a count")
            };
            let all: Vec<u32> = (0..input.positions.len() as u32).collect();
            let p = lpnn_core::placement::polish::polish(input, &all, k)?.expect("polished");
            Ok(finish(p.kept, |_| 0.0, std::time::Instant::now()))
        }
    }
    let (level, _, beside, _) = thin_walls_with_and_without_surface();
    let tracer = level.tracer();
    let target = JobTarget::Budget(beside.positions.len() / 4);
    let scored = Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2).unwrap();
    let every = Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2)
        .unwrap()
        .with_pool(PolishPool::All);
    let place = |m: &dyn lpnn_core::placement::PlacementMethod| {
        lpnn_bake::job::place(&tracer, &beside, m, target, Default::default(), 0).unwrap()
    };
    let (a, b, c) = (place(&scored), place(&every), place(&PolishEvery));
    assert_eq!(
        b.placement.kept, c.placement.kept,
        "the pool is every candidate"
    );
    let details = |o: &lpnn_bake::job::BakeOutput| o.placement.details.clone().unwrap();
    assert_eq!(details(&a)["pool"], "scores");
    assert_eq!(details(&b)["pool"], "all");
    let report = |o: &lpnn_bake::job::BakeOutput| o.report.unwrap();
    let (ra, rb) = (report(&a), report(&b));
    let hidden = |r: &lpnn_core::eval::Report| r.leaks.as_ref().unwrap().mean_share;
    eprintln!(
        "scored: {}% hidden {}; every: {}% hidden {}",
        ra.layout.display_percent,
        hidden(&ra),
        rb.layout.display_percent,
        hidden(&rb)
    );
    assert!(
        hidden(&rb) < 0.8 * hidden(&ra),
        "hidden weight {} on every candidate, {} on the scores' pool",
        hidden(&rb),
        hidden(&ra)
    );
}
