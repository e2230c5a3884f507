//! glTF import: the shared scenes, transforms, primitive modes and every bad input we promise
//! to reject with an error naming the file and the part.

mod common;

use common::{shared_scene, write};
use glam::Vec3;
use lpnn_bake::scene::LightKind;
use lpnn_bake::scene::import::{self, error::Part};
use lpnn_tests::Gltf;
use serde_json::json;

#[test]
fn shared_scenes_load_with_expected_counts() {
    for (name, triangles, lights) in [
        ("CornellBox.glb", 36, 0),
        ("cornell_box.glb", 4_410, 0),
        ("cornell_box.meshopt.glb", 4_410, 0),
        ("PCCMExample.glb", 12, 1),
        ("MixedLightingExample/MixedLightingExample.gltf", 40_898, 1),
    ] {
        let s = import::load(&shared_scene(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.triangle_count(), triangles, "{name}");
        assert_eq!(s.lights.len(), lights, "{name}");
    }
}

#[test]
fn shared_scene_materials_and_lights_are_read() {
    let cb = import::load(&shared_scene("CornellBox.glb")).unwrap();
    // Emitter: factor 1 x KHR_materials_emissive_strength 100.
    assert!(
        cb.materials
            .iter()
            .any(|m| m.emissive == Vec3::splat(100.0))
    );
    let pccm = import::load(&shared_scene("PCCMExample.glb")).unwrap();
    assert_eq!(pccm.lights[0].kind, LightKind::Point);
    assert!((pccm.lights[0].intensity.x - 108_702.83).abs() < 0.1);
    assert_eq!(pccm.textures.len(), 1, "the embedded base colour texture");
    let mixed = import::load(&shared_scene(
        "MixedLightingExample/MixedLightingExample.gltf",
    ))
    .unwrap();
    assert_eq!(mixed.lights[0].kind, LightKind::Directional);
    assert!(mixed.textures.len() >= 2, "base colour JPEGs are decoded");
    assert!(
        mixed.materials.iter().any(|m| m
            .base_color_texture
            .is_some_and(|t| t.transform != [1.0, 0.0, 0.0, 1.0, 0.0, 0.0])),
        "KHR_texture_transform is read"
    );
}

#[test]
fn meshopt_scene_matches_the_plain_one_within_quantization() {
    let a = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let b = import::load(&shared_scene("cornell_box.meshopt.glb")).unwrap();
    assert_eq!(a.triangle_count(), b.triangle_count());
    let world = |s: &lpnn_bake::scene::Scene| -> Vec<[Vec3; 3]> {
        s.positions
            .iter()
            .map(|t| t.map(|p| s.to_world(p).as_vec3()))
            .collect()
    };
    let (wa, wb) = (world(&a), world(&b));
    // Quantization: 16-bit positions over meshes of a few metres, plus node transforms.
    let tol = 2e-3;
    let mut grid: std::collections::HashMap<[i32; 3], Vec<usize>> = Default::default();
    let cell = |p: Vec3| (p / 0.05).floor().as_ivec3().to_array();
    for (i, t) in wa.iter().enumerate() {
        grid.entry(cell((t[0] + t[1] + t[2]) / 3.0))
            .or_default()
            .push(i);
    }
    let mut worst = 0.0f32;
    for t in &wb {
        let c = (t[0] + t[1] + t[2]) / 3.0;
        let k = cell(c);
        let mut best = f32::INFINITY;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    for &i in grid
                        .get(&[k[0] + dx, k[1] + dy, k[2] + dz])
                        .into_iter()
                        .flatten()
                    {
                        // Same triangle up to a rotation of its vertices (winding kept).
                        for r in 0..3 {
                            let d = (0..3)
                                .map(|v| (wa[i][(v + r) % 3] - t[v]).length())
                                .fold(0.0, f32::max);
                            best = best.min(d);
                        }
                    }
                }
            }
        }
        worst = worst.max(best);
    }
    assert!(worst < tol, "largest vertex distance {worst} m");
}

#[test]
fn nested_transforms_place_triangles() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Gltf::new();
    let mesh = g.mesh(
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        None,
        None,
        4,
    );
    // child: matrix translate (0, 0, 5); parent: TRS scale 2, rotate 90 degrees about Y, move +x 10.
    let child = g.node(json!({"mesh": mesh, "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,5,1]}));
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let parent = g.node(json!({"children": [child], "translation": [10.0, 0.0, 0.0], "rotation": [0.0, s, 0.0, s], "scale": [2.0, 2.0, 2.0]}));
    g.root(parent);
    let scene = import::load(&write(dir.path(), "nested.glb", &g)).unwrap();
    let t = scene.positions[0].map(|p| scene.to_world(p).as_vec3());
    // p -> R(S(p + (0,0,5))) + (10,0,0); R maps x -> -z, z -> x.
    let expect = [
        Vec3::new(20.0, 0.0, 0.0),
        Vec3::new(20.0, 0.0, -2.0),
        Vec3::new(20.0, 2.0, 0.0),
    ];
    for (a, b) in t.iter().zip(expect) {
        assert!((*a - b).length() < 1e-4, "{a} vs {b}");
    }
}

#[test]
fn mirrored_nodes_keep_front_faces() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Gltf::new();
    let mesh = g.mesh(
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        None,
        None,
        4,
    );
    let n = g.node(json!({"mesh": mesh, "scale": [-1.0, 1.0, 1.0]}));
    g.root(n);
    let s = import::load(&write(dir.path(), "mirror.glb", &g)).unwrap();
    let t = s.positions[0];
    // The original faces +z; mirrored in x it must still face +z.
    assert!((t[1] - t[0]).cross(t[2] - t[0]).z > 0.0);
}

#[test]
fn strips_fans_points_and_lines() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Gltf::new();
    let quad = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let strip = g.mesh(&quad, None, None, 5);
    let fan = g.mesh(&quad, Some(&[0, 1, 3, 2]), None, 6);
    let points = g.mesh(&quad, None, None, 0);
    let lines = g.mesh(&quad, None, None, 1);
    for m in [strip, fan, points, lines] {
        g.instance(m);
    }
    let s = import::load(&write(dir.path(), "modes.glb", &g)).unwrap();
    assert_eq!(s.triangle_count(), 4);
    assert_eq!(s.stats.skipped_point_line_primitives, 2);
    // Every converted triangle faces +z (strip winding alternates correctly).
    for t in &s.positions {
        assert!((t[1] - t[0]).cross(t[2] - t[0]).z > 0.0);
    }
}

#[test]
fn spot_and_directional_lights_are_oriented() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = Gltf::new();
    let mesh = g.mesh(
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        None,
        None,
        4,
    );
    g.instance(mesh);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    g.light(
        json!({"type": "spot", "intensity": 10.0, "color": [1.0, 0.5, 0.25], "range": 4.0, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.4}}),
        json!({"translation": [0.0, 3.0, 0.0], "rotation": [-s, 0.0, 0.0, s]}),
    );
    g.light(json!({"type": "directional", "intensity": 2.0}), json!({}));
    let scene = import::load(&write(dir.path(), "lights.glb", &g)).unwrap();
    let spot = scene.lights[0];
    assert!(
        (spot.direction - Vec3::NEG_Y).length() < 1e-5,
        "{}",
        spot.direction
    );
    assert_eq!(spot.intensity, Vec3::new(10.0, 5.0, 2.5));
    assert_eq!(spot.range, Some(4.0));
    assert!(
        matches!(spot.kind, LightKind::Spot { cos_inner, cos_outer } if (cos_inner - 0.2f32.cos()).abs() < 1e-6 && (cos_outer - 0.4f32.cos()).abs() < 1e-6)
    );
    assert!((scene.to_world(spot.position).as_vec3() - Vec3::new(0.0, 3.0, 0.0)).length() < 1e-5);
    assert_eq!(scene.lights[1].direction, Vec3::NEG_Z);
}

/// A valid one-triangle GLB to break.
fn triangle() -> Gltf {
    let mut g = Gltf::new();
    let mesh = g.mesh(
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        Some(&[0, 1, 2]),
        None,
        4,
    );
    g.instance(mesh);
    g
}

fn expect_error(g: &Gltf, name: &str, part: impl Fn(&Part) -> bool, words: &str) {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), name, g);
    let e = import::load(&p).expect_err("must fail");
    let text = e.to_string();
    assert!(part(&e.part), "{name}: wrong part in {text}");
    assert!(text.contains(name), "{name}: file not named in {text}");
    assert!(text.contains(words), "{name}: {text:?} lacks {words:?}");
}

#[test]
fn bad_inputs_are_errors_naming_file_and_part() {
    let mut g = triangle();
    g.uses("KHR_draco_mesh_compression", true);
    expect_error(
        &g,
        "draco.glb",
        |p| matches!(p, Part::Extension(e) if e == "KHR_draco_mesh_compression"),
        "not supported",
    );

    let mut g = triangle();
    g.json["accessors"][0]["count"] = json!(1000);
    expect_error(&g, "range.glb", |p| *p == Part::Accessor(0), "do not fit");
    // Counts that cannot be allocated are errors before any allocation, with or without a view.
    for (name, view) in [("huge.glb", true), ("huge_noview.glb", false)] {
        let mut g = triangle();
        g.json["accessors"][0]["count"] = json!(1u64 << 62);
        if !view {
            g.json["accessors"][0]
                .as_object_mut()
                .unwrap()
                .remove("bufferView");
        }
        // Without a view the validator already refuses a POSITION accessor.
        let words = if view { "count" } else { "" };
        expect_error(&g, name, |p| !view || *p == Part::Accessor(0), words);
    }

    let mut g = triangle();
    g.json["accessors"][1]["bufferView"] = json!(99);
    expect_error(
        &g,
        "badindex.glb",
        |p| matches!(p, Part::Json(s) if s.contains("accessors[1]")),
        "",
    );

    let mut g = Gltf::new();
    let mesh = g.mesh(
        &[[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]],
        None,
        None,
        4,
    );
    g.instance(mesh);
    expect_error(&g, "nan.glb", |p| *p == Part::Accessor(0), "not finite");

    let mut g = Gltf::new();
    let mesh = g.mesh(
        &[[0.0, 0.0, 0.0], [f32::INFINITY, 0.0, 0.0], [0.0, 1.0, 0.0]],
        None,
        None,
        4,
    );
    g.instance(mesh);
    // The JSON bounds are finite (JSON has no infinity); the binary data is not.
    g.json["accessors"][0]["min"] = json!([0.0, 0.0, 0.0]);
    g.json["accessors"][0]["max"] = json!([1.0, 1.0, 0.0]);
    expect_error(&g, "inf.glb", |p| *p == Part::Accessor(0), "not finite");

    let mut g = triangle();
    g.json["accessors"][1] =
        json!({"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"});
    let mut bad = g.clone();
    // Index 7 into 3 vertices.
    let off = bad.json["bufferViews"][1]["byteOffset"].as_u64().unwrap() as usize;
    bad.bin[off..off + 4].copy_from_slice(&7u32.to_le_bytes());
    expect_error(
        &bad,
        "index.glb",
        |p| *p == Part::Accessor(1),
        "out of range",
    );

    let mut g = Gltf::new();
    let mesh = g.mesh(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], None, None, 1);
    g.instance(mesh);
    expect_error(&g, "lines.glb", |p| *p == Part::Scene, "no triangles");

    let g = Gltf::new();
    expect_error(&g, "empty.glb", |p| *p == Part::Scene, "no triangles");

    let mut g = triangle();
    g.json["nodes"][0]["children"] = json!([0]);
    expect_error(
        &g,
        "cycle.glb",
        |p| matches!(p, Part::Node(0) | Part::Json(_)),
        "",
    );

    // A .gltf whose buffer file is missing.
    let dir = tempfile::tempdir().unwrap();
    let g = triangle();
    let mut doc = g.json.clone();
    doc["buffers"] = json!([{"byteLength": g.bin.len(), "uri": "missing.bin"}]);
    let p = dir.path().join("nobuffer.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let e = import::load(&p).unwrap_err();
    assert_eq!(e.part, Part::Buffer(0));
    assert!(
        e.to_string().contains("missing.bin") && e.to_string().contains("nobuffer.gltf"),
        "{e}"
    );

    // A missing image.
    let mut doc = g.json.clone();
    doc["buffers"] = json!([{"byteLength": g.bin.len(), "uri": "tri.bin"}]);
    std::fs::write(dir.path().join("tri.bin"), &g.bin).unwrap();
    doc["images"] = json!([{"uri": "gone.png"}]);
    doc["textures"] = json!([{"source": 0}]);
    doc["materials"] = json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
    doc["meshes"][0]["primitives"][0]["material"] = json!(0);
    let p = dir.path().join("noimage.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let e = import::load(&p).unwrap_err();
    assert_eq!(e.part, Part::Image(0), "{e}");

    // Not glTF at all, and a truncated GLB.
    let p = dir.path().join("junk.glb");
    std::fs::write(&p, b"this is not a glTF file").unwrap();
    assert_eq!(import::load(&p).unwrap_err().part, Part::File);
    let full = triangle().to_glb();
    std::fs::write(&p, &full[..full.len() / 2]).unwrap();
    let e = import::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("truncated GLB")
            && e.contains(&format!("declares {} bytes", full.len()))
            && e.contains(&format!("the file has {}", full.len() / 2)),
        "{e}"
    );
    // Cut inside the binary chunk but with the header's length patched to match: the chunk says it.
    let mut cut = full[..full.len() - 8].to_vec();
    let n = cut.len() as u32;
    cut[8..12].copy_from_slice(&n.to_le_bytes());
    std::fs::write(&p, &cut).unwrap();
    let e = import::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("chunk 1 (BIN)") && e.contains("past the file's end"),
        "{e}"
    );
    assert_eq!(
        import::load(&dir.path().join("absent.glb"))
            .unwrap_err()
            .part,
        Part::File
    );
}

#[test]
fn uris_stay_in_the_scene_folder_and_never_read_forever() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("level");
    std::fs::create_dir(&dir).unwrap();
    let g = triangle();
    std::fs::write(root.path().join("outside.bin"), &g.bin).unwrap();
    let with_uri = |uri: &str| {
        let mut doc = g.json.clone();
        doc["buffers"] = json!([{"byteLength": g.bin.len(), "uri": uri}]);
        let p = dir.join("scene.gltf");
        std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
        p
    };
    // A path leaving the folder is refused, and read when allowed.
    let p = with_uri("../outside.bin");
    let e = import::load(&p).unwrap_err();
    assert_eq!(e.part, Part::Buffer(0));
    assert!(e.to_string().contains("outside the scene's folder"), "{e}");
    assert!(
        e.outside_folder,
        "typed, so that a caller can say how to allow it"
    );
    assert!(
        !e.to_string().contains("--"),
        "no command-line flag in the library: {e}"
    );
    // Found through the transparent wrappers a job returns it in.
    use lpnn_bake::job::{error::is_outside_folder, level::LevelError};
    assert!(is_outside_folder(&e));
    let wrapped = lpnn_bake::RunError::Level(LevelError::Import(import::load(&p).unwrap_err()));
    assert!(is_outside_folder(&wrapped));
    let allow = import::ImportOptions {
        allow_outside_folder: true,
    };
    assert!(import::load_with(&p, allow).is_ok());
    // An absolute path too.
    let abs = root.path().join("outside.bin");
    let e = import::load(&with_uri(abs.to_str().unwrap())).unwrap_err();
    assert!(e.to_string().contains("outside the scene's folder"), "{e}");
    // A device is not a buffer, even when allowed: it would be read forever.
    let e = import::load_with(&with_uri("/dev/urandom"), allow).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
    assert!(!is_outside_folder(&e), "refused for another reason");
    // Nor through a link inside the folder.
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink("/dev/urandom", dir.join("random.bin")).unwrap();
        let e = import::load(&with_uri("random.bin")).unwrap_err();
        assert!(e.to_string().contains("outside the scene's folder"), "{e}");
    }
    // A file longer than byteLength is read up to it only.
    let mut long = g.bin.clone();
    long.extend(vec![0u8; 4096]);
    std::fs::write(dir.join("long.bin"), &long).unwrap();
    assert!(import::load(&with_uri("long.bin")).is_ok());
}

#[test]
fn generated_levels_reach_their_size() {
    let dir = tempfile::tempdir().unwrap();
    let g = lpnn_tests::levels::atrium(120_000);
    let s = import::load(&write(dir.path(), "atrium.glb", &g)).unwrap();
    assert!(s.triangle_count() >= 100_000, "{}", s.triangle_count());
    assert_eq!(s.lights.len(), 3);
    let g = lpnn_tests::levels::corridors(4, 4);
    let s = import::load(&write(dir.path(), "corridors.glb", &g)).unwrap();
    assert_eq!(s.lights.len(), 4);
}

#[test]
fn extreme_transforms_are_errors_not_panics() {
    // One triangle at the origin and one placed by `node` (JSON of the node, mesh added).
    let with_node = |node: serde_json::Value| {
        let mut g = triangle();
        let mesh = g.mesh(
            &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            Some(&[0, 1, 2]),
            None,
            4,
        );
        let mut n = node;
        n["mesh"] = serde_json::json!(mesh);
        let i = g.node(n);
        g.root(i);
        g
    };
    let cases = [
        (
            "scale_1e20.glb",
            serde_json::json!({"scale": [1e20, 1e20, 1e20]}),
            "beyond",
        ),
        (
            "translation_1e30.glb",
            serde_json::json!({"translation": [1e30, 0.0, 0.0]}),
            "beyond",
        ),
        (
            "matrix_1e30.glb",
            serde_json::json!({"matrix": [1e30, 0, 0, 0, 0, 1e30, 0, 0, 0, 0, 1e30, 0, 0, 0, 0, 1]}),
            "beyond",
        ),
        (
            "far_1e8.glb",
            serde_json::json!({"translation": [1e8, 0.0, 0.0]}),
            "spans",
        ),
    ];
    for (name, node, words) in cases {
        expect_error(&with_node(node), name, |_| true, words);
    }
    // Far but sane: a level 1,000 km out still imports.
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "far_ok.glb",
        &with_node(serde_json::json!({"translation": [1e6, 0.0, 2.0]})),
    );
    let scene = import::load(&p).expect("1,000 km apart is within the limit");
    assert!((scene.bounds_max - scene.bounds_min).max_element() > 0.9e6);
}

#[test]
fn negative_emission_and_inverted_spot_cones_are_errors() {
    for (name, factor, strength) in [
        ("neg_factor.glb", -1.0f32, 1.0f32),
        ("neg_strength.glb", 1.0, -5.0),
    ] {
        let mut g = triangle();
        let m = g.material([0.5; 3], [factor, 0.0, 0.0], Some(strength), false);
        g.json["meshes"][0]["primitives"][0]["material"] = serde_json::json!(m);
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), name, &g);
        let e = import::load(&p).expect_err(name).to_string();
        assert!(
            e.contains(name) && e.contains("materials[0]"),
            "{name}: {e}"
        );
    }
    let mut g = triangle();
    g.light(
        serde_json::json!({"type": "spot", "intensity": 10.0, "spot": {"innerConeAngle": 0.7, "outerConeAngle": 0.5}}),
        serde_json::json!({"translation": [0.0, 1.0, 0.0]}),
    );
    expect_error(
        &g,
        "spot.glb",
        |p| matches!(p, Part::Node(_)),
        "innerConeAngle",
    );
}

#[test]
fn quantized_positions_need_their_extension() {
    let mut g = triangle();
    g.json["accessors"][0]["componentType"] = serde_json::json!(5123);
    expect_error(&g, "quantized.glb", |_| true, "KHR_mesh_quantization");
    // Declared, the same file is read (its u16 positions, whatever they make).
    g.uses("KHR_mesh_quantization", true);
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "quantized_ok.glb", &g);
    if let Err(e) = import::load(&p) {
        assert!(!e.to_string().contains("KHR_mesh_quantization"), "{e}");
    }
}

/// `g`'s GLB with the JSON text `from` replaced by `to` (padded with spaces to its length).
fn patched_glb(g: &Gltf, from: &str, to: &str) -> Vec<u8> {
    let glb = g.to_glb();
    let at = glb
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .unwrap_or_else(|| panic!("{from} not in the GLB"));
    assert!(to.len() <= from.len());
    let mut out = glb.clone();
    let padded = format!("{to:<width$}", width = from.len());
    out[at..at + from.len()].copy_from_slice(padded.as_bytes());
    out
}

#[test]
fn buffers_images_lights_and_nodes_break_no_assumption_of_the_gltf_crate() {
    let dir = tempfile::tempdir().unwrap();
    let load = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let e = import::load(&p).expect_err(name).to_string();
        assert!(e.contains(name), "{e}");
        e
    };
    // A buffer whose byteLength is 0 while its views read the whole binary chunk.
    let g = triangle();
    let n = g.bin.len();
    let e = load(
        "zero.glb",
        &patched_glb(
            &g,
            &format!("\"buffers\":[{{\"byteLength\":{n}}}]"),
            "\"buffers\":[{\"byteLength\":0}]",
        ),
    );
    assert!(
        e.contains("buffers[0].byteLength") && e.contains("missing or 0"),
        "{e}"
    );
    // No byteLength at all (a .gltf with its buffer beside it).
    let mut doc = g.json.clone();
    std::fs::write(dir.path().join("tri.bin"), &g.bin).unwrap();
    doc["buffers"] = json!([{"uri": "tri.bin"}]);
    let e = load("nolength.gltf", &serde_json::to_vec(&doc).unwrap());
    assert!(e.contains("buffers[0]"), "{e}");
    // A GLB whose binary chunk is longer than its buffer: the views read within byteLength.
    let mut g = triangle();
    g.json["bufferViews"][0]["byteLength"] = json!(n + 4);
    g.bin.extend([0u8; 8]);
    let long = patched_glb(
        &g,
        &format!("\"buffers\":[{{\"byteLength\":{}}}]", n + 8),
        &format!("\"buffers\":[{{\"byteLength\":{n}}}]"),
    );
    let e = load("short.glb", &long);
    assert!(
        e.contains("bufferView 0") && e.contains("outside buffer 0"),
        "{e}"
    );
    // An image with no source, and one in a view without its mime type.
    for (name, image, words) in [
        ("nosource.glb", json!({}), "neither a uri nor a bufferView"),
        ("nomime.glb", json!({"bufferView": 0}), "images[0].mimeType"),
        (
            "noview.glb",
            json!({"bufferView": 99, "mimeType": "image/png"}),
            "bufferView 99",
        ),
        (
            "both.glb",
            json!({"bufferView": 0, "uri": "a.png"}),
            "both a uri and a bufferView",
        ),
    ] {
        let mut g = triangle();
        g.json["images"] = json!([image]);
        g.json["textures"] = json!([{"source": 0}]);
        g.json["materials"] = json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
        g.json["meshes"][0]["primitives"][0]["material"] = json!(0);
        let e = load(name, &g.to_glb());
        assert!(e.contains(words), "{name}: {e}");
    }
    // A light's range must be above 0.
    for range in [-1.0, 0.0] {
        let mut g = triangle();
        g.light(
            json!({"type": "point", "intensity": 1.0, "range": range}),
            json!({}),
        );
        let e = load("range.glb", &g.to_glb());
        assert!(
            e.contains("lights[0].range") && e.contains("above 0"),
            "{e}"
        );
    }
    // Nodes that share a child: a DAG 40 deep would ask for 2^40 instances.
    let mut g = triangle();
    let mesh = g.json["nodes"][0]["mesh"].clone();
    let mut below = g.node(json!({"mesh": mesh}));
    for _ in 0..40 {
        let a = g.node(json!({"children": [below]}));
        let b = g.node(json!({"children": [below]}));
        below = g.node(json!({"children": [a, b]}));
    }
    g.root(below);
    let t = std::time::Instant::now();
    let e = load("dag.glb", &g.to_glb());
    assert!(e.contains("is a child of node 2 and of node 3"), "{e}");
    assert!(t.elapsed().as_secs() < 10, "refused before instancing");
    // A root that is also a child, and a root listed twice.
    let mut g = triangle();
    let child = g.node(json!({"mesh": 0}));
    let parent = g.node(json!({"children": [child]}));
    g.root(parent);
    g.root(child);
    let e = load("rootchild.glb", &g.to_glb());
    assert!(
        e.contains(&format!("node {child} is a root of the scene and a child")),
        "{e}"
    );
    let mut g = triangle();
    g.root(0);
    let e = load("twice.glb", &g.to_glb());
    assert!(e.contains("node 0 is listed twice"), "{e}");
}

#[test]
fn meshopt_claims_are_bounded_before_allocation() {
    let dir = tempfile::tempdir().unwrap();
    let n = triangle().bin.len();
    for (name, ext, words) in [
        (
            "count.glb",
            json!({"buffer": 0, "byteLength": n, "byteStride": 4, "count": 1u64 << 45, "mode": "ATTRIBUTES"}),
            "more than the 1073741824",
        ),
        (
            "stride.glb",
            json!({"buffer": 0, "byteLength": n, "byteStride": 12, "count": 1u64 << 62, "mode": "ATTRIBUTES"}),
            "bad byteStride",
        ),
    ] {
        let mut g = triangle();
        g.uses("EXT_meshopt_compression", false);
        g.json["bufferViews"][0]["extensions"] = json!({"EXT_meshopt_compression": ext});
        let p = write(dir.path(), name, &g);
        let e = import::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("bufferView 0") && e.contains(words),
            "{name}: {e}"
        );
    }
    // A fallback buffer claiming 2^45 bytes is never allocated.
    let mut g = triangle();
    g.uses("EXT_meshopt_compression", false);
    let mut doc = g.json.clone();
    std::fs::write(dir.path().join("tri.bin"), &g.bin).unwrap();
    doc["buffers"] = json!([
        {"byteLength": n, "uri": "tri.bin"},
        {"byteLength": 1u64 << 45, "extensions": {"EXT_meshopt_compression": {"fallback": true}}}
    ]);
    let p = dir.path().join("fallback.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let s = import::load(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.triangle_count(), 1);
}

#[test]
fn files_read_lists_the_scene_and_what_it_names() {
    let dir = tempfile::tempdir().unwrap();
    let g = triangle();
    let mut doc = g.json.clone();
    doc["buffers"] = json!([{"byteLength": g.bin.len(), "uri": "my%20tri.bin"}]);
    doc["images"] = json!([{"uri": "sub/a.png"}, {"uri": "data:image/png;base64,AAAA"}]);
    let p = dir.path().join("t.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    assert_eq!(
        import::files_read(&p),
        vec![
            p.clone(),
            dir.path().join("my tri.bin"),
            dir.path().join("sub/a.png")
        ]
    );
    // A GLB's JSON chunk is read, not its binary chunk: an embedded buffer names no file.
    let glb = write(dir.path(), "t.glb", &g);
    assert_eq!(import::files_read(&glb), vec![glb.clone()]);
    // What cannot be parsed is left to the import: the scene alone.
    let junk = dir.path().join("junk.gltf");
    std::fs::write(&junk, b"{").unwrap();
    assert_eq!(import::files_read(&junk), vec![junk.clone()]);
}
