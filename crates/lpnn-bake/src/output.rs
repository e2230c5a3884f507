//! Files the chain writes: the candidates as JSON, the feature matrix as `.npy`. Every file is
//! written through [`write_atomic`]: to a temporary sibling renamed into place, so a failed or
//! interrupted run never leaves a half-written file or destroys the previous one.

use crate::pipeline::{CandidateSet, ChainSettings};
use lpnn_core::candidates::CandidateClass;
use lpnn_core::features::{FEATURES, FeatureLayout};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

/// An output that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot write: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

/// Outputs a run could not write, found before any work is done ([`check_outputs`]).
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{}: the output is the input {}; refusing to overwrite it", output.display(), input.display())]
    IsInput { output: PathBuf, input: PathBuf },
    #[error("{}: named for two outputs ({} and {})", output.display(), first.display(), output.display())]
    Twice { output: PathBuf, first: PathBuf },
    #[error("{}: the folder {} does not exist", output.display(), folder.display())]
    NoFolder { output: PathBuf, folder: PathBuf },
    #[error("{}: the file is read-only; refusing to replace it", output.display())]
    ReadOnly { output: PathBuf },
    #[error("{}: cannot write in {}: {source}", output.display(), folder.display())]
    NotWritable {
        output: PathBuf,
        folder: PathBuf,
        source: std::io::Error,
    },
}

/// Refuses, before a run bakes anything, outputs that [`write_atomic`] would fail on or that
/// would destroy data: an output that is one of the `inputs` or named twice, a folder that is
/// missing or not writable, a read-only file. Paths are compared with their folders resolved.
pub fn check_outputs(inputs: &[&Path], outputs: &[&Path]) -> Result<(), OutputError> {
    let resolve = |p: &Path| -> PathBuf {
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::canonicalize(&dir)
            .unwrap_or(dir)
            .join(p.file_name().unwrap_or_default())
    };
    let ins: Vec<PathBuf> = inputs.iter().map(|p| resolve(p)).collect();
    for (k, o) in outputs.iter().enumerate() {
        let output = o.to_path_buf();
        let r = resolve(o);
        if let Some(i) = ins.iter().position(|i| *i == r) {
            return Err(OutputError::IsInput {
                output,
                input: inputs[i].to_path_buf(),
            });
        }
        if let Some(j) = outputs[..k].iter().position(|p| resolve(p) == r) {
            return Err(OutputError::Twice {
                output,
                first: outputs[j].to_path_buf(),
            });
        }
        let folder = r.parent().map(PathBuf::from).unwrap_or_default();
        if !folder.is_dir() {
            return Err(OutputError::NoFolder { output, folder });
        }
        if std::fs::metadata(o).is_ok_and(|m| m.is_file() && m.permissions().readonly()) {
            return Err(OutputError::ReadOnly { output });
        }
        let probe = folder.join(format!(".lpnn-write-check.{}.tmp", std::process::id()));
        if let Err(source) = std::fs::write(&probe, b"") {
            return Err(OutputError::NotWritable {
                output,
                folder,
                source,
            });
        }
        let _ = std::fs::remove_file(&probe);
    }
    Ok(())
}

/// Temporary files being written now, so that an interrupted run can remove them
/// ([`remove_temporaries`], called from the binary's SIGINT/SIGTERM handler).
static PENDING: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Removes the temporary files of writes still in progress (on an interrupt).
pub fn remove_temporaries() {
    let pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
    for p in pending.iter() {
        let _ = std::fs::remove_file(p);
    }
}

/// The temporary sibling of `name` written by process `pid`: `.NAME.lpnn-PID.tmp`.
fn temporary_name(name: &str, pid: u32) -> String {
    format!(".{name}.lpnn-{pid}.tmp")
}

/// Removes temporaries of `name` left in `dir` by runs that no longer exist (killed hard).
fn remove_stale(dir: &Path, name: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let prefix = format!(".{name}.lpnn-");
    for e in entries.flatten() {
        let f = e.file_name();
        let f = f.to_string_lossy();
        let Some(pid) = f
            .strip_prefix(&prefix)
            .and_then(|r| r.strip_suffix(".tmp"))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        // Linux: a live process has /proc/PID; elsewhere leave them be.
        if Path::new("/proc/self").exists() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Writes `bytes` to `path` without ever leaving it half-written:
/// - a regular file (or a new one) is written to a temporary sibling and renamed into place,
///   keeping the old file's permissions; a read-only one is refused;
/// - a symbolic link is followed: its target is replaced so, and the link kept;
/// - anything else (`/dev/null`, a pipe, a terminal) is written to directly, as a shell would.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let fail = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let mut target = path.to_path_buf();
    if let Ok(m) = std::fs::symlink_metadata(path)
        && m.file_type().is_symlink()
    {
        target = std::fs::canonicalize(path).map_err(fail)?;
    }
    let old = std::fs::metadata(&target).ok();
    if let Some(m) = &old {
        if m.is_dir() {
            return Err(fail(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a folder",
            )));
        }
        if !m.is_file() {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .open(&target)
                .map_err(fail)?;
            return f.write_all(bytes).map_err(fail);
        }
        if m.permissions().readonly() {
            return Err(fail(std::io::Error::new(
                std::io::ErrorKind::PermissionDenied,
                "the file is read-only (left as it is)",
            )));
        }
    }
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = target.file_name().ok_or_else(|| {
        fail(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a file name",
        ))
    })?;
    let name = name.to_string_lossy();
    remove_stale(&dir, &name);
    let tmp = dir.join(temporary_name(&name, std::process::id()));
    PENDING
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .push(tmp.clone());
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        if let Some(m) = &old {
            f.set_permissions(m.permissions())?;
        }
        f.sync_all()?;
        std::fs::rename(&tmp, &target)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    PENDING
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .retain(|p| p != &tmp);
    result.map_err(fail)
}

/// The shape and data of a little-endian f32 `.npy` in C order (what [`npy_f32`] and numpy
/// write), or what is wrong with it.
pub fn read_npy_f32(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f32>), String> {
    read_npy(bytes, "<f4", f32::from_le_bytes)
}

/// As [`read_npy_f32`], for little-endian i64 (numpy's default integers: the trainer's
/// neighbour indices).
pub fn read_npy_i64(bytes: &[u8]) -> Result<(Vec<usize>, Vec<i64>), String> {
    read_npy(bytes, "<i8", i64::from_le_bytes)
}

/// An `.npy` of `W`-byte elements `descr`, each read by `from`.
fn read_npy<T, const W: usize>(
    bytes: &[u8],
    descr: &str,
    from: fn([u8; W]) -> T,
) -> Result<(Vec<usize>, Vec<T>), String> {
    let (shape, body) = npy_body(bytes, descr)?;
    let data = body
        .chunks_exact(W)
        .map(|c| from(c.try_into().expect("W bytes")))
        .collect();
    Ok((shape, data))
}

/// An `.npy`'s shape and data bytes, checked to be `descr` in C order.
fn npy_body<'a>(bytes: &'a [u8], descr: &str) -> Result<(Vec<usize>, &'a [u8]), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an .npy file".into());
    }
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = bytes
        .get(10..10 + len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("truncated or non-UTF-8 header")?;
    if !header.contains(&format!("'{descr}'")) || !header.contains("'fortran_order': False") {
        return Err(format!("not {descr} in C order: {header}"));
    }
    let shape: Vec<usize> = header
        .split("'shape': (")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .ok_or("no shape")?
        .split(',')
        .filter(|x| !x.trim().is_empty())
        .map(|x| x.trim().parse().map_err(|_| format!("bad shape {x:?}")))
        .collect::<Result<_, _>>()?;
    let body = &bytes[10 + len..];
    let size = descr[2..].parse::<usize>().expect("a byte width");
    let n: usize = shape.iter().product();
    if body.len() != size * n {
        return Err(format!("{} data bytes for shape {shape:?}", body.len()));
    }
    Ok((shape, body))
}

/// The `.npy` (format 1.0) bytes of a row-major little-endian f32 matrix.
pub fn npy_f32(rows: usize, cols: usize, data: &[f32]) -> Vec<u8> {
    assert_eq!(rows * cols, data.len());
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[derive(Serialize)]
struct Conventions {
    axes: &'static str,
    units: &'static str,
    sh_basis: &'static str,
    sh_layout: &'static str,
    sh_quantity: &'static str,
}

/// The conventions every lpnn file states.
const CONVENTIONS: Conventions = Conventions {
    axes: "glTF: right-handed, +Y up, -Z forward",
    units: "metres; radiance in the scene's emissive units, punctual lights in candela and lux",
    sh_basis: "real orthonormal L2 spherical harmonics, index l(l+1)+m, no Condon-Shortley phase, world axes",
    sh_layout: "27 floats, coefficient-major, RGB innermost: c0.r c0.g c0.b c1.r ...",
    sh_quantity: "incoming radiance (not convolved); irradiance = band l times pi, 2pi/3, pi/4",
};

#[derive(Serialize)]
struct CandidateOut<'a> {
    index: usize,
    position: [f64; 3],
    class: CandidateClass,
    #[serde(skip_serializing_if = "Option::is_none")]
    row: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sh: Option<Vec<f32>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    features: Option<&'a [f32]>,
}

#[derive(Serialize)]
struct CandidatesFile<'a> {
    format: &'static str,
    version: u32,
    scene: String,
    conventions: Conventions,
    feature_layout: FeatureLayout,
    settings: SettingsOut,
    lattice: LatticeOut,
    counts: lpnn_core::candidates::ClassCounts,
    timings: crate::pipeline::Timings,
    npy: Option<String>,
    candidates: Vec<CandidateOut<'a>>,
}

#[derive(Serialize)]
struct LatticeOut {
    origin: [f64; 3],
    spacing: f32,
    dims: [u32; 3],
}

#[derive(Serialize)]
struct SettingsOut {
    samples: u32,
    bounces: u32,
    seed: u64,
    classify: crate::classify::ClassifySettings,
    features: lpnn_core::features::FeatureParams,
}

/// The candidates JSON and the `.npy` of the free candidates' features (rows in candidate index
/// order; each free candidate's `row` names its row).
pub fn candidates_files(
    set: &CandidateSet,
    settings: &ChainSettings,
    scene: &Path,
    npy_name: Option<&str>,
) -> (Vec<u8>, Vec<u8>) {
    let mut rows = Vec::new();
    let mut candidates = Vec::with_capacity(set.classes.len());
    for i in 0..set.classes.len() {
        let row = set.features[i].as_ref().map(|f| {
            rows.extend_from_slice(f);
            rows.len() / FEATURES - 1
        });
        let free = set.classes[i] == CandidateClass::Free;
        candidates.push(CandidateOut {
            index: i,
            position: set.world_position(i).to_array(),
            class: set.classes[i],
            row,
            sh: free.then(|| set.sh[i].to_flat().to_vec()),
            features: set.features[i].as_ref().map(|f| f.as_slice()),
        });
    }
    let origin = set.origin + set.lattice.origin.as_dvec3();
    let file = CandidatesFile {
        format: "lpnn-candidates",
        version: 1,
        scene: scene.display().to_string(),
        conventions: CONVENTIONS,
        feature_layout: FeatureLayout::LPNN_UNITY_30_V1,
        settings: SettingsOut {
            samples: settings.radiance.samples,
            bounces: settings.radiance.bounces,
            seed: settings.radiance.seed,
            classify: settings.classify,
            features: settings.features,
        },
        lattice: LatticeOut {
            origin: origin.to_array(),
            spacing: set.lattice.spacing,
            dims: set.lattice.dims.to_array(),
        },
        counts: set.counts,
        timings: set.timings,
        npy: npy_name.map(str::to_owned),
        candidates,
    };
    let json = serde_json::to_vec_pretty(&file).expect("candidates serialise");
    let npy = npy_f32(rows.len() / FEATURES, FEATURES, &rows);
    (json, npy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn writes_never_destroy_what_the_path_names() {
        use std::os::unix::fs::{PermissionsExt, symlink};
        let dir = tempfile::tempdir().unwrap();
        // A symlink is followed: its target gets the bytes, the link stays a link.
        let real = dir.path().join("real.json");
        std::fs::write(&real, b"old").unwrap();
        let link = dir.path().join("link.json");
        symlink(&real, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
        // The mode is kept.
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&real, b"newer").unwrap();
        let mode = std::fs::metadata(&real).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        // A read-only file is refused and left as it is.
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o444)).unwrap();
        let e = write_atomic(&real, b"x").unwrap_err();
        assert!(e.to_string().contains("read-only"), "{e}");
        assert_eq!(std::fs::read(&real).unwrap(), b"newer");
        // A device is written through, not replaced by a regular file.
        write_atomic(Path::new("/dev/null"), b"gone").unwrap();
        let m = std::fs::metadata("/dev/null").unwrap();
        assert!(!m.is_file(), "/dev/null is still a device");
        // A folder is an error.
        assert!(write_atomic(dir.path(), b"x").is_err());
        // Temporaries of a run that died are removed by the next write; a live one's stay.
        let out = dir.path().join("out.json");
        let dead = dir.path().join(temporary_name("out.json", u32::MAX - 1));
        let live = dir
            .path()
            .join(temporary_name("out.json", std::process::id()));
        std::fs::write(&dead, b"stale").unwrap();
        write_atomic(&out, b"ok").unwrap();
        assert!(!dead.exists(), "the dead run's temporary is gone");
        assert!(
            !live.exists(),
            "this run's own temporary was renamed into place"
        );
        assert_eq!(std::fs::read(&out).unwrap(), b"ok");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    }

    #[test]
    fn npy_header_is_aligned() {
        let b = npy_f32(2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert!(
            std::str::from_utf8(&b[10..10 + hlen])
                .unwrap()
                .contains("'shape': (2, 3)")
        );
        assert_eq!(b.len(), 10 + hlen + 24);
        assert_eq!(
            f32::from_le_bytes(b[10 + hlen..14 + hlen].try_into().unwrap()),
            1.0
        );
        assert_eq!(
            read_npy_f32(&b),
            Ok((vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
        );
        let data = [1.0, -2.5, f32::MIN_POSITIVE, 4.0, 5.0, 6.0];
        assert_eq!(read_npy_f32(&npy_f32(3, 2, &data)).unwrap().1, data);
        // numpy's int64, as `np.save(f, np.array([[7, -1]]))` writes it.
        let mut i = b"\x93NUMPY\x01\x00".to_vec();
        let h = "{'descr': '<i8', 'fortran_order': False, 'shape': (1, 2), }";
        i.extend((h.len() as u16).to_le_bytes());
        i.extend(h.as_bytes());
        i.extend(7i64.to_le_bytes());
        i.extend((-1i64).to_le_bytes());
        assert_eq!(read_npy_i64(&i), Ok((vec![1, 2], vec![7, -1])));
        assert!(read_npy_i64(&b).is_err(), "f32 is not i64");
        assert!(read_npy_f32(&b[..b.len() - 1]).is_err());
        assert!(read_npy_f32(b"junk").is_err());
    }

    #[test]
    fn atomic_write_replaces_and_keeps_old_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        // A path whose folder does not exist fails and leaves nothing behind.
        let bad = dir.path().join("missing/out.json");
        assert!(write_atomic(&bad, b"x").is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}

/// Probes read back from a file: world positions and SH, with how they were baked.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeFile {
    pub positions: Vec<glam::DVec3>,
    pub sh: Vec<lpnn_core::sh::Sh9Rgb>,
    pub samples: u32,
    pub bounces: u32,
    /// World box of the candidate lattice (cell faces), metres.
    pub bounds: (glam::DVec3, glam::DVec3),
    /// The scene the file says it was baked from (its provenance), if it says.
    pub scene: Option<String>,
}

impl ProbeFile {
    /// Why these probes may not belong to the scene at `scene` (world bounds `scene_bounds`,
    /// metres): the provenance names another file, or probes lie outside the bounds by more
    /// than 1% of their size. Such a file still evaluates, but its error means little.
    pub fn mismatches(
        &self,
        scene: &Path,
        scene_bounds: (glam::DVec3, glam::DVec3),
    ) -> Vec<String> {
        let mut out = Vec::new();
        let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some(baked) = &self.scene
            && name(Path::new(baked)) != name(scene)
        {
            out.push(format!("it was baked for {baked}, not {}", scene.display()));
        }
        let (lo, hi) = scene_bounds;
        let margin = (hi - lo) * 0.01;
        let outside = self
            .positions
            .iter()
            .filter(|p| p.cmplt(lo - margin).any() || p.cmpgt(hi + margin).any())
            .count();
        if outside > 0 {
            out.push(format!(
                "{outside} of its {} probes lie outside the bounds of {}",
                self.positions.len(),
                scene.display()
            ));
        }
        out
    }
}

/// A probe file that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {part}: {message}", path.display())]
pub struct ReadError {
    pub path: PathBuf,
    /// JSON path of the bad part (`candidates[3].sh`), or "file".
    pub part: String,
    pub message: String,
}

/// Reads the probes of a layout (`lpnn bake`) or the free candidates of a candidates file
/// (`lpnn features`). A layout has no lattice, so its bounds are `scene_bounds` (world).
pub fn read_probes(
    path: &Path,
    scene_bounds: (glam::DVec3, glam::DVec3),
) -> Result<ProbeFile, ReadError> {
    let fail = |part: &str, message: String| ReadError {
        path: path.to_path_buf(),
        part: part.to_string(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| fail("file", format!("cannot read: {e}")))?;
    let format = serde_json::from_slice::<serde_json::Value>(&bytes)
        .map_err(|e| fail("file", format!("not JSON: {e}")))?["format"]
        .clone();
    if format != lpnn_core::layout::FORMAT {
        return parse_candidates(path, &bytes);
    }
    let layout =
        lpnn_core::layout::Layout::from_json(&bytes).map_err(|e| fail("layout", e.to_string()))?;
    // Measure what the engine will load: the file's own tetrahedra, checked to be exactly the
    // ones the probes define.
    layout
        .check_tetrahedra()
        .map_err(|e| fail("layout", e.to_string()))?;
    Ok(ProbeFile {
        positions: layout
            .probes
            .iter()
            .map(|p| glam::DVec3::from_array(p.position))
            .collect(),
        sh: layout.sh().map_err(|e| fail("layout", e.to_string()))?,
        samples: layout.provenance.samples,
        bounces: layout.provenance.bounces,
        bounds: scene_bounds,
        scene: Some(layout.provenance.scene.clone()),
    })
}

/// Reads the free candidates of an `lpnn features` file as probes.
pub fn read_candidates(path: &Path) -> Result<ProbeFile, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| ReadError {
        path: path.to_path_buf(),
        part: "file".into(),
        message: format!("cannot read: {e}"),
    })?;
    parse_candidates(path, &bytes)
}

/// [`read_candidates`] on bytes already read from `path`.
fn parse_candidates(path: &Path, bytes: &[u8]) -> Result<ProbeFile, ReadError> {
    let fail = |part: &str, message: String| ReadError {
        path: path.to_path_buf(),
        part: part.to_string(),
        message,
    };
    let v: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| fail("file", format!("not JSON: {e}")))?;
    if v["format"] != "lpnn-candidates" {
        return Err(fail(
            "format",
            format!(
                "expected \"lpnn-layout\" or \"lpnn-candidates\", found {}",
                v["format"]
            ),
        ));
    }
    let num = |part: &str, x: &serde_json::Value| {
        x.as_f64().ok_or_else(|| fail(part, "not a number".into()))
    };
    let vec3 = |part: &str, x: &serde_json::Value| -> Result<glam::DVec3, ReadError> {
        let a = x
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| fail(part, "expected 3 numbers".into()))?;
        let p = glam::DVec3::new(num(part, &a[0])?, num(part, &a[1])?, num(part, &a[2])?);
        if !p.is_finite() {
            return Err(fail(part, "not finite".into()));
        }
        Ok(p)
    };
    let samples = v["settings"]["samples"]
        .as_u64()
        .ok_or_else(|| fail("settings.samples", "missing".into()))? as u32;
    let bounces = v["settings"]["bounces"]
        .as_u64()
        .ok_or_else(|| fail("settings.bounces", "missing".into()))? as u32;
    let origin = vec3("lattice.origin", &v["lattice"]["origin"])?;
    let spacing = num("lattice.spacing", &v["lattice"]["spacing"])?;
    let dims = vec3("lattice.dims", &v["lattice"]["dims"])?;
    let half = glam::DVec3::splat(spacing * 0.5);
    let bounds = (
        origin - half,
        origin + (dims - glam::DVec3::ONE) * spacing + half,
    );
    let list = v["candidates"]
        .as_array()
        .ok_or_else(|| fail("candidates", "missing".into()))?;
    let (mut positions, mut sh) = (Vec::new(), Vec::new());
    for (i, c) in list.iter().enumerate() {
        if c["class"] != "free" {
            continue;
        }
        positions.push(vec3(&format!("candidates[{i}].position"), &c["position"])?);
        let part = format!("candidates[{i}].sh");
        let a = c["sh"]
            .as_array()
            .filter(|a| a.len() == 27)
            .ok_or_else(|| fail(&part, "expected 27 numbers".into()))?;
        let mut flat = [0.0f32; 27];
        for (k, x) in a.iter().enumerate() {
            flat[k] = num(&part, x)? as f32;
        }
        if flat.iter().any(|x| !x.is_finite()) {
            return Err(fail(&part, "not finite".into()));
        }
        sh.push(lpnn_core::sh::Sh9Rgb::from_flat(&flat));
    }
    if positions.is_empty() {
        return Err(fail(
            "candidates",
            "no free candidate to use as a probe".into(),
        ));
    }
    Ok(ProbeFile {
        positions,
        sh,
        samples,
        bounces,
        bounds,
        scene: v["scene"].as_str().map(str::to_string),
    })
}

/// How the scene with its layout is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GltfFormat {
    /// Binary glTF (`.glb`): the JSON chunk rewritten, the binary chunk kept.
    Glb,
    /// JSON glTF (`.gltf`), self-contained: the binary chunk becomes a base64 data URI.
    Json,
}

impl GltfFormat {
    /// The format an output path's extension names (`.glb` or `.gltf`), or None.
    pub fn from_path(path: &Path) -> Option<GltfFormat> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "glb" => Some(GltfFormat::Glb),
            "gltf" => Some(GltfFormat::Json),
            _ => None,
        }
    }
}

/// The scene file at `scene` with `layout_json` in `extras.lpnn` of its default scene object,
/// written as `format`. Files the scene names by relative URI are embedded as data URIs (read
/// under the importer's rules), so the result loads from any folder.
pub fn gltf_with_layout(
    scene: &Path,
    layout_json: &[u8],
    format: GltfFormat,
    options: crate::gltf_import::ImportOptions,
) -> Result<Vec<u8>, ReadError> {
    use base64::Engine;
    let fail = |part: &str, message: String| ReadError {
        path: scene.to_path_buf(),
        part: part.into(),
        message,
    };
    let bytes = std::fs::read(scene).map_err(|e| fail("file", format!("cannot read: {e}")))?;
    let layout: serde_json::Value =
        serde_json::from_slice(layout_json).map_err(|e| fail("layout", e.to_string()))?;
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        let glb = gltf::Glb::from_slice(&bytes).map_err(|e| fail("file", format!("GLB: {e}")))?;
        (glb.json.into_owned(), glb.bin.map(|b| b.into_owned()))
    } else {
        (bytes, None)
    };
    let mut doc: serde_json::Value =
        serde_json::from_slice(&json_bytes).map_err(|e| fail("file", format!("JSON: {e}")))?;
    let index = doc["scene"].as_u64().unwrap_or(0) as usize;
    let scenes = doc
        .get_mut("scenes")
        .and_then(|s| s.as_array_mut())
        .ok_or_else(|| fail("scenes", "missing".into()))?;
    let target = scenes
        .get_mut(index)
        .ok_or_else(|| fail(&format!("scenes[{index}]"), "missing".into()))?;
    let Some(target) = target.as_object_mut() else {
        return Err(fail(&format!("scenes[{index}]"), "not an object".into()));
    };
    let extras = target
        .entry("extras")
        .or_insert_with(|| serde_json::json!({}));
    if !extras.is_object() {
        *extras = serde_json::json!({});
    }
    extras["lpnn"] = layout;
    // External files become data URIs; the binary chunk too, for JSON output.
    let b64 = base64::engine::general_purpose::STANDARD;
    use crate::gltf_import::{Limit, error::Part};
    let parts = [
        ("buffers", Part::Buffer as fn(usize) -> Part),
        ("images", Part::Image),
    ];
    for (kind, part) in parts {
        let Some(items) = doc.get_mut(kind).and_then(|v| v.as_array_mut()) else {
            continue;
        };
        for (i, item) in items.iter_mut().enumerate() {
            let uri = item.get("uri").and_then(|u| u.as_str()).map(str::to_owned);
            // A buffer's file is embedded up to its byteLength (the importer reads no more);
            // an image whole, within the importer's size limit.
            let limit = match kind {
                "buffers" => Limit::Prefix(item["byteLength"].as_u64().unwrap_or(0)),
                _ => Limit::Whole(crate::gltf_import::MAX_IMAGE_FILE),
            };
            let data = match uri {
                Some(u) if u.starts_with("data:") => continue,
                Some(u) => crate::gltf_import::read_scene_uri(scene, &u, part(i), limit, options)
                    .map_err(|e| fail(&format!("{kind}[{i}]"), e.message))?,
                None if kind == "buffers" && i == 0 && format == GltfFormat::Json => match &bin {
                    Some(b) => b.clone(),
                    None => continue,
                },
                None => continue,
            };
            let mime = item
                .get("mimeType")
                .and_then(|m| m.as_str())
                .unwrap_or("application/octet-stream")
                .to_owned();
            item["uri"] =
                serde_json::Value::String(format!("data:{mime};base64,{}", b64.encode(&data)));
        }
    }
    let js = serde_json::to_vec(&doc).expect("JSON serialises");
    match format {
        GltfFormat::Json => Ok(js),
        GltfFormat::Glb => {
            let mut js = js;
            while !js.len().is_multiple_of(4) {
                js.push(b' ');
            }
            let bin = bin.map(|mut b| {
                b.resize(b.len().next_multiple_of(4), 0);
                b
            });
            let length = 12 + 8 + js.len() + bin.as_ref().map_or(0, |b| 8 + b.len());
            let glb = gltf::Glb {
                header: gltf::binary::Header {
                    magic: *b"glTF",
                    version: 2,
                    length: u32::try_from(length)
                        .map_err(|_| fail("file", format!("{length} bytes: too large for GLB")))?,
                },
                json: std::borrow::Cow::Owned(js),
                bin: bin.map(std::borrow::Cow::Owned),
            };
            glb.to_vec().map_err(|e| fail("file", format!("GLB: {e}")))
        }
    }
}
