//! Every output of the binary, bit for bit, against `golden/outputs.sha256`: the hashes were
//! written by the build before the library took over the job from the binary (issue 26), so a
//! refactor that moves one bit of a layout, a candidates file, a glTF, a report or a picture
//! fails here. Timings (keys ending in `_s`, `seconds`) and the scene's path are taken out
//! before hashing: they are the only parts that differ from run to run and from checkout to
//! checkout.
//!
//! After a change that is meant to move results, run the test with `LPNN_BLESS=1` to rewrite the
//! hashes, and say why in the commit.

mod common;

use common::{lpnn, scene};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const GOLDEN: &str = "tests/golden/outputs.sha256";

/// Runs `lpnn` with `args` (the scene path substituted for `{scene}` and `dir` for `{dir}`).
fn run(dir: &Path, scene: &Path, args: &[&str]) -> Vec<u8> {
    let args: Vec<String> = args
        .iter()
        .map(|a| {
            a.replace("{scene}", &scene.display().to_string())
                .replace("{dir}", &dir.display().to_string())
        })
        .collect();
    let r = lpnn().arg("-q").args(&args).output().unwrap();
    assert!(
        r.status.success(),
        "lpnn {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&r.stderr)
    );
    r.stdout
}

/// Timings and paths out, everything else as written.
fn normalize(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.retain(|k, _| !(k.ends_with("_s") || k == "seconds"));
            for (k, x) in m.iter_mut() {
                if (k == "scene" || k == "layout") && x.is_string() {
                    let name = Path::new(x.as_str().unwrap())
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    *x = Value::String(name);
                } else {
                    normalize(x);
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(normalize),
        _ => {}
    }
}

fn json_bytes(bytes: &[u8]) -> Vec<u8> {
    let mut v: Value = serde_json::from_slice(bytes).unwrap();
    normalize(&mut v);
    serde_json::to_vec(&v).unwrap()
}

/// A GLB's JSON chunk normalized (it embeds the layout with its timings), its binary chunk as
/// it is.
fn glb_bytes(bytes: &[u8]) -> Vec<u8> {
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let mut out = json_bytes(bytes[20..20 + json_len].trim_ascii_end());
    out.extend_from_slice(&bytes[20 + json_len..]);
    out
}

/// The CSV without its time columns.
fn csv_bytes(bytes: &[u8]) -> Vec<u8> {
    let text = String::from_utf8(bytes.to_vec()).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<bool> = header.iter().map(|h| !h.ends_with("_s")).collect();
    let mut out = String::new();
    for line in std::iter::once(header.join(",").as_str()).chain(lines) {
        let cells: Vec<&str> = line
            .split(',')
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(c, _)| c)
            .collect();
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out.into_bytes()
}

fn hash(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Every file under `dir`, by its path relative to it, hashed after normalization; the
/// compare's plots of error against time and Markdown table (a time column) are left out.
fn outputs(dir: &Path, label: &str, into: &mut BTreeMap<String, String>) {
    let mut files: Vec<PathBuf> = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p);
            }
        }
    }
    for p in files {
        let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.contains("time") || name.starts_with("sweep") || name == "compare.md" {
            continue;
        }
        let bytes = std::fs::read(&p).unwrap();
        let normalized = match p.extension().and_then(|e| e.to_str()) {
            Some("json" | "gltf") => json_bytes(&bytes),
            Some("glb") => glb_bytes(&bytes),
            Some("csv") => csv_bytes(&bytes),
            _ => bytes,
        };
        into.insert(format!("{label}/{rel}"), hash(&normalized));
    }
}

/// One scene's runs: every subcommand, every method, both glTF forms, `--max-error`.
fn scene_runs(label: &str, scene: &Path, lattice: &[&str], into: &mut BTreeMap<String, String>) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let with = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        v.extend(lattice.iter().map(|s| s.to_string()));
        v
    };
    let go = |args: Vec<String>| {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        run(d, scene, &refs)
    };
    go(with(&[
        "features",
        "--scene",
        "{scene}",
        "--out",
        "{dir}/features.json",
    ]));
    for (name, method) in [
        ("lpnn", &["--method", "lpnn"][..]),
        ("lpnn-no-polish", &["--method", "lpnn", "--no-polish"][..]),
        ("greedy", &["--method", "greedy"][..]),
        ("uniform", &["--method", "uniform"][..]),
        ("random", &["--method", "random"][..]),
        ("geometric", &["--method", "geometric"][..]),
    ] {
        let mut args = with(&["bake", "--scene", "{scene}", "--eps", "48"]);
        args.extend(method.iter().map(|s| s.to_string()));
        args.extend([
            "--out".into(),
            format!("{{dir}}/{name}.json"),
            "--gltf-out".into(),
            format!("{{dir}}/{name}.glb"),
        ]);
        go(args);
    }
    go(with(&[
        "bake",
        "--scene",
        "{scene}",
        "--eps",
        "48",
        "--max-error",
        "12",
        "--out",
        "{dir}/max-error.json",
        "--gltf-out",
        "{dir}/max-error.gltf",
    ]));
    let report = go(vec![
        "eval".into(),
        "--scene".into(),
        "{scene}".into(),
        "--layout".into(),
        "{dir}/greedy.json".into(),
        "--eps".into(),
        "40".into(),
        "--json".into(),
    ]);
    std::fs::write(d.join("eval.json"), report).unwrap();
    let table = go(vec![
        "eval".into(),
        "--scene".into(),
        "{scene}".into(),
        "--layout".into(),
        "{dir}/lpnn.json".into(),
        "--eps".into(),
        "40".into(),
    ]);
    std::fs::write(d.join("eval.txt"), table).unwrap();
    let table = go(with(&[
        "compare",
        "--scene",
        "{scene}",
        "--methods",
        "lpnn,greedy,uniform,random,geometric",
        "--rt",
        "0.5,0.8",
        "--eps",
        "48",
        "--samples-sweep",
        "8,16",
        "--out-dir",
        "{dir}/compare",
    ]));
    // The table printed to stdout has a time column: its first column (method and R_t) and
    // error columns are kept by hashing the CSV instead; the sweep lines carry times too.
    let _ = table;
    go(vec![
        "preview".into(),
        "--scene".into(),
        "{scene}".into(),
        "--width".into(),
        "32".into(),
        "--height".into(),
        "24".into(),
        "--spp".into(),
        "2".into(),
        "--out".into(),
        "{dir}/preview.png".into(),
    ]);
    // Every glTF written is valid glTF, whatever its bytes.
    let gltf: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "glb" || x == "gltf"))
        .collect();
    assert_eq!(gltf.len(), 7, "{gltf:?}");
    common::validate_gltf(&gltf);
    outputs(d, label, into);
}

fn all_outputs() -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    let lattice = ["--resolution", "6", "--samples", "32"];
    scene_runs("PCCMExample", &scene("PCCMExample.glb"), &lattice, &mut map);
    let sky = [
        "--sky",
        "0.4,0.5,0.6",
        "--resolution",
        "10",
        "--samples",
        "32",
    ];
    scene_runs("cornell_box", &scene("cornell_box.glb"), &lattice, &mut map);
    let dir = tempfile::tempdir().unwrap();
    let level = dir.path().join("corridors.glb");
    lpnn_tests::levels::corridors(2, 4).write(&level).unwrap();
    scene_runs(
        "corridors",
        &level,
        &["--resolution", "24", "--samples", "32"],
        &mut map,
    );
    let level = dir.path().join("procedural.glb");
    let g = lpnn_tests::procedural::level(7);
    g.gltf.write(&level).unwrap();
    scene_runs("procedural-7", &level, &sky, &mut map);
    map
}

#[test]
fn every_output_is_bit_identical_to_the_recorded_build() {
    let got = all_outputs();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(GOLDEN);
    let text: String = got.iter().map(|(k, v)| format!("{v}  {k}\n")).collect();
    if std::env::var_os("LPNN_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, text).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap();
    let want: BTreeMap<String, String> = want
        .lines()
        .filter_map(|l| l.split_once("  "))
        .map(|(h, k)| (k.to_string(), h.to_string()))
        .collect();
    let differ: Vec<String> = want
        .keys()
        .chain(got.keys())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter(|k| want.get(*k) != got.get(*k))
        .map(|k| {
            format!(
                "{k}: recorded {}, now {}",
                want.get(k).map_or("-", |s| s.as_str()),
                got.get(k).map_or("-", |s| s.as_str())
            )
        })
        .collect();
    assert!(
        differ.is_empty(),
        "{} of {} outputs differ from {GOLDEN}:\n{}",
        differ.len(),
        want.len(),
        differ.join("\n")
    );
}
