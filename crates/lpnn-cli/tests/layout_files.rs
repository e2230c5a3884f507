//! Layouts in binary glTF (#23, large outputs): `--out layout.glb` and `--gltf-out` hold the
//! probes, SH and tetrahedra as accessors in the binary buffer; the Khronos glTF Validator
//! reports no error on them; `eval` and the library read them as they read JSON.

mod common;

use common::{assert_ok, lpnn, scene, validate_gltf};
use std::path::Path;

fn bake(scene: &Path, extra: &[&str]) {
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--method",
            "uniform",
            "--samples",
            "16",
            "--eps",
            "16",
        ])
        .args(["--rt", "0.8", "--seed", "3", "--scene"])
        .arg(scene)
        .args(extra)
        .output()
        .unwrap();
    assert_ok(&r);
}

/// The layout at `path`, read by the library, without its timings (two runs differ there).
fn layout(path: &Path) -> lpnn_core::layout::Layout {
    let mut l = lpnn_bake::io::read_layout(path).unwrap_or_else(|e| panic!("{e}"));
    l.provenance.timings = Default::default();
    l
}

fn eval(scene: &Path, layout: &Path) -> serde_json::Value {
    let r = lpnn()
        .args([
            "-q",
            "eval",
            "--eps",
            "16",
            "--ref-samples",
            "16",
            "--json",
            "--scene",
        ])
        .arg(scene)
        .arg("--layout")
        .arg(layout)
        .output()
        .unwrap();
    assert_ok(&r);
    let mut v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    // The file's name and the time differ; the error does not.
    let m = v.as_object_mut().unwrap();
    assert!(
        m.remove("layout").is_some() && m.remove("seconds").is_some(),
        "{m:?}"
    );
    v
}

#[test]
fn binary_layouts_validate_and_read_back_as_the_json_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name);
    let cornell = scene("cornell_box.glb");
    bake(
        &cornell,
        &["--out", &s(&d("a.json")), "--gltf-out", &s(&d("a.glb"))],
    );
    bake(
        &cornell,
        &["--out", &s(&d("b.glb")), "--gltf-out", &s(&d("b.gltf"))],
    );
    let json = layout(&d("a.json"));
    assert!(json.tetrahedra.len() > 10, "a volume layout");
    validate_gltf(&[d("a.glb"), d("b.glb"), d("b.gltf")]);
    for f in ["a.glb", "b.glb", "b.gltf"] {
        assert!(layout(&d(f)) == json, "{f} holds the layout of a.json");
    }
    // The .glb layout is several times smaller than its JSON.
    let size = |f: &str| std::fs::metadata(d(f)).unwrap().len();
    assert!(
        size("b.glb") * 2 < size("a.json"),
        "{} {}",
        size("b.glb"),
        size("a.json")
    );
    // `eval` measures every form alike.
    let want = eval(&cornell, &d("a.json"));
    for f in ["a.glb", "b.glb", "b.gltf"] {
        assert_eq!(eval(&cornell, &d(f)), want, "{f}");
    }
    // A scene without a binary chunk (a .gltf with its buffer and images in files): they and
    // the layout's arrays become the GLB's one binary chunk, and the scene loads the same;
    // meshopt-compressed views and their fallback buffer keep pointing at their bytes.
    for (name, stem) in [
        ("MixedLightingExample/MixedLightingExample.gltf", "m"),
        ("cornell_box.meshopt.glb", "o"),
    ] {
        let source = scene(name);
        let (json, glb) = (d(&format!("{stem}.json")), d(&format!("{stem}.glb")));
        bake(&source, &["--out", &s(&json), "--gltf-out", &s(&glb)]);
        validate_gltf(std::slice::from_ref(&glb));
        assert!(layout(&glb) == layout(&json), "{name}");
        let (a, b) = (
            lpnn_bake::scene::import::load(&glb).unwrap(),
            lpnn_bake::scene::import::load(&source).unwrap(),
        );
        assert_eq!(a.positions, b.positions, "{name}");
        assert_eq!(a.textures, b.textures, "{name}");
    }
}

#[test]
fn a_damaged_binary_layout_is_refused_with_the_part_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name);
    let cornell = scene("cornell_box.glb");
    bake(&cornell, &["--out", &s(&d("l.glb"))]);
    let bytes = std::fs::read(d("l.glb")).unwrap();
    let cut = d("cut.glb");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    // An accessor that points past its buffer.
    let (json, bin) = lpnn_core::layout::glb::split(&bytes).unwrap();
    let mut doc: serde_json::Value = serde_json::from_slice(json).unwrap();
    let sh = doc["scenes"][0]["extras"]["lpnn"]["arrays"]["sh"]
        .as_u64()
        .unwrap() as usize;
    doc["accessors"][sh]["byteOffset"] = serde_json::json!(1 << 28);
    let far = d("far.glb");
    std::fs::write(
        &far,
        lpnn_core::layout::glb::join(&serde_json::to_vec(&doc).unwrap(), bin),
    )
    .unwrap();
    // A glTF without a layout.
    for (file, words) in [
        (&cut, "GLB"),
        (&far, &format!("extras.lpnn.arrays.sh: accessors[{sh}]")[..]),
        (&cornell, "no extras.lpnn"),
    ] {
        let r = lpnn()
            .args(["-q", "eval", "--eps", "16", "--scene"])
            .arg(&cornell)
            .arg("--layout")
            .arg(file)
            .output()
            .unwrap();
        assert!(!r.status.success());
        let e = String::from_utf8_lossy(&r.stderr);
        assert!(
            e.contains(&*file.to_string_lossy()) && e.contains(words),
            "{e}"
        );
        assert!(!e.contains("panicked"), "{e}");
    }
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}
