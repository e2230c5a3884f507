//! The probes of a layout or a candidates file, for `lpnn eval`.

use super::candidates::parse_candidates;
use super::probe_file::{FileKind, ProbeFile, ReadError, kind_of};
use lpnn_core::layout::Layout;
use std::path::Path;

/// Reads the probes of a layout (`lpnn bake`) or the free candidates of a candidates file
/// (`lpnn features`). A layout has no lattice, so its bounds are `scene_bounds` (world).
pub fn read_probes(
    path: &Path,
    scene_bounds: (glam::DVec3, glam::DVec3),
) -> Result<ProbeFile, ReadError> {
    parse_probes(path, &super::probe_file::read_bytes(path)?, scene_bounds)
}

/// [`read_probes`] on bytes already read from `path` (the fuzz target `eval_probes` enters
/// here): a layout or a candidates file whose probes an evaluation can use, or why not.
pub fn parse_probes(
    path: &Path,
    bytes: &[u8],
    scene_bounds: (glam::DVec3, glam::DVec3),
) -> Result<ProbeFile, ReadError> {
    let fail = |part: &str, message: String| ReadError::new(path, part, message);
    let layout = match kind_of(path, bytes)? {
        FileKind::Json(format) if format.as_deref() != Some(lpnn_core::layout::FORMAT) => {
            return parse_candidates(path, bytes, format);
        }
        kind => layout_of(path, bytes, kind)?,
    };
    // Measure what the engine will load: the file's own tetrahedra, checked to be exactly the
    // ones the probes define.
    layout
        .check_tetrahedra()
        .map_err(|e| fail("layout", lpnn_core::error::chain(&e)))?;
    Ok(ProbeFile {
        positions: layout.positions(),
        sh: layout
            .sh()
            .map_err(|e| fail("layout", lpnn_core::error::chain(&e)))?,
        samples: layout.provenance.probe_samples(),
        bounces: layout.provenance.bounces,
        bounds: scene_bounds,
        scene: Some(layout.provenance.scene.clone()),
        scenarios: layout
            .scenarios
            .iter()
            .map(|s| {
                let sh = layout
                    .scenario_sh(&s.name)
                    .map_err(|e| fail("layout", lpnn_core::error::chain(&e)))?;
                Ok((s.name.clone(), s.settings.clone(), sh))
            })
            .collect::<Result<_, ReadError>>()?,
    })
}

/// Reads the layout at `path` in any of its forms: JSON, a `.glb` layout file, or a scene
/// written with `--gltf-out` (binary or JSON glTF), checked as [`Layout::from_json`] checks.
pub fn read_layout(path: &Path) -> Result<Layout, ReadError> {
    parse_layout(path, &super::probe_file::read_bytes(path)?)
}

/// [`read_layout`] on bytes already read from `path`.
pub fn parse_layout(path: &Path, bytes: &[u8]) -> Result<Layout, ReadError> {
    layout_of(path, bytes, kind_of(path, bytes)?)
}

/// The layout in `bytes`, a file of `kind`.
fn layout_of(path: &Path, bytes: &[u8], kind: FileKind) -> Result<Layout, ReadError> {
    match kind {
        FileKind::Gltf => super::gltf::layout_in_gltf(path, bytes),
        FileKind::Json(_) => Layout::from_json(bytes)
            .map_err(|e| ReadError::new(path, "layout", lpnn_core::error::chain(&e))),
    }
}

/// The reach the layout in `bytes` records (`provenance.reach`), if they are a layout and it
/// records one; bytes that cannot be read say so when they are read for their probes. Only
/// the JSON is parsed: a glTF's binary chunk is not decoded.
pub fn recorded_reach(bytes: &[u8]) -> Option<lpnn_core::reach::ReachRecord> {
    #[derive(serde::Deserialize)]
    struct File {
        provenance: Option<Provenance>,
        asset: Option<serde::de::IgnoredAny>,
    }
    #[derive(serde::Deserialize)]
    struct Provenance {
        reach: Option<lpnn_core::reach::ReachRecord>,
    }
    let json = match bytes.starts_with(&lpnn_core::layout::glb::MAGIC) {
        true => lpnn_core::layout::glb::split(bytes).ok()?.0,
        false => bytes,
    };
    let file: File = serde_json::from_slice(json).ok()?;
    if file.asset.is_none() {
        return file.provenance?.reach;
    }
    // A glTF: the layout's provenance lies in its default scene's extras.
    let doc: serde_json::Value = serde_json::from_slice(json).ok()?;
    let p = lpnn_core::layout::glb::extras_of(&doc)?
        .get("provenance")?
        .clone();
    serde_json::from_value::<Provenance>(p).ok()?.reach
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probe_files_no_bake_could_write_are_refused() {
        let base: serde_json::Value = serde_json::from_str(include_str!(
            "../../../../fuzz/corpus/read_layout/cornell_5.json"
        ))
        .unwrap();
        let bounds = (glam::DVec3::splat(-10.0), glam::DVec3::splat(10.0));
        let parse = |v: &serde_json::Value| {
            parse_probes(Path::new("l.json"), &serde_json::to_vec(v).unwrap(), bounds)
        };
        assert!(parse(&base).is_ok());
        for (edit, words) in [
            (
                ("/probes/0/position/0", serde_json::json!(1e300)),
                "beyond 1e10",
            ),
            (("/probes/0/sh/0", serde_json::json!(3e38)), "beyond 1e30"),
            (
                ("/provenance/samples", serde_json::json!(4_294_967_295u64)),
                "provenance.samples",
            ),
            (
                ("/provenance/samples", serde_json::json!(0)),
                "provenance.samples",
            ),
            (
                ("/provenance/final_samples", serde_json::json!(0)),
                "provenance.final_samples",
            ),
            (
                ("/provenance/samples", serde_json::json!(4_294_967_296u64)),
                "expected u32",
            ),
            (
                ("/provenance/bounces", serde_json::json!(1_000_000)),
                "provenance.bounces",
            ),
        ] {
            let mut v = base.clone();
            // A field the file lacks (the final bake's directions) is added.
            v["provenance"]["final_samples"] = serde_json::json!(64);
            *v.pointer_mut(edit.0).unwrap() = edit.1;
            let e = parse(&v).expect_err(edit.0).to_string();
            assert!(e.contains(words), "{}: {e}", edit.0);
        }
    }
}
