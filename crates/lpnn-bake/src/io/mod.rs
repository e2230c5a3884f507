//! Files the chain writes: the candidates as JSON, the feature matrix as `.npy`. Every file is
//! written through [`write_atomic`]: to a temporary sibling renamed into place, so a failed or
//! interrupted run never leaves a half-written file or destroys the previous one.

use crate::chain::{CandidateSet, ChainSettings};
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
    #[source]
    pub source: std::io::Error,
}

/// Outputs a run may not write, found before any work is done ([`Outputs::check`]), or a
/// write that failed at the end ([`Outputs::commit`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OutputError {
    #[error("{}: the output is the input {}; refusing to overwrite it", output.display(), input.display())]
    IsInput { output: PathBuf, input: PathBuf },
    #[error("{}: named for two outputs ({} and {})", output.display(), first.display(), output.display())]
    Twice { output: PathBuf, first: PathBuf },
    #[error("{}: the folder {} does not exist", output.display(), folder.display())]
    NoFolder { output: PathBuf, folder: PathBuf },
    #[error("{}: the file is read-only; refusing to replace it", output.display())]
    ReadOnly { output: PathBuf },
    #[error("{}: is a folder; name a file", output.display())]
    IsFolder { output: PathBuf },
    #[error(
        "{}: is a symbolic link (to {}); lpnn never writes through a link to a file: name the file itself, or remove the link",
        output.display(), target.display()
    )]
    Link { output: PathBuf, target: PathBuf },
    #[error("{}: a FIFO that no process reads; start its reader first", output.display())]
    NoReader { output: PathBuf },
    #[error("{}: not a file name", output.display())]
    NotAFileName { output: PathBuf },
    #[error("{}: cannot write in {}: {source}", output.display(), folder.display())]
    NotWritable {
        output: PathBuf,
        folder: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: was not among the outputs checked before the run", output.display())]
    NotChecked { output: PathBuf },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Where an output's bytes go.
#[derive(Debug)]
enum Sink {
    /// A regular file (or a new one) at `target` (its folder resolved): written to a temporary
    /// sibling and renamed into place, keeping the old file's permissions.
    File {
        target: PathBuf,
        old: Option<std::fs::Permissions>,
    },
    /// A stream (`/dev/stdout`, a pipe, a device): written to directly, as a shell would.
    Stream,
}

#[derive(Debug)]
struct Planned {
    /// The path as the caller named it (for messages).
    path: PathBuf,
    sink: Sink,
    bytes: Option<Vec<u8>>,
}

/// The outputs of one run: checked together before any work ([`Outputs::check`]), given their
/// bytes as the run makes them ([`Outputs::set`]), and written together at its end
/// ([`Outputs::commit`]). Whatever fails or interrupts the run, every output keeps what it held
/// or every output is new:
/// - each file is written to a temporary sibling, and only when all are written (and every
///   stream output has taken its bytes) are they renamed into place, under the lock that the
///   interrupt handler ([`remove_temporaries`]) takes;
/// - an output that is an input of the run (after resolving links and `..`, or the same file
///   under another name), a folder, a read-only file, a symbolic link to a file (never written
///   through: refused), an output named twice, a missing or unwritable folder, a name too long
///   for a temporary beside it, or a FIFO without a reader is refused before any work;
/// - streams (`/dev/stdout`, `/dev/null`, pipes, devices) are written to directly, before the
///   renames, so a full device (`/dev/full`) leaves every file as it was.
#[derive(Debug, Default)]
pub struct Outputs {
    planned: Vec<Planned>,
    /// Folders to create at the commit (they did not exist at the check).
    folders: Vec<PathBuf>,
}

/// The folder a path lies in (`.` for a bare name).
fn folder_of(p: &Path) -> PathBuf {
    p.parent()
        .map_or(PathBuf::from("."), |d| or_dot(d).to_path_buf())
}

/// `p`, or `.` for the empty path (the parent of a bare name).
fn or_dot(p: &Path) -> &Path {
    if p.as_os_str().is_empty() {
        Path::new(".")
    } else {
        p
    }
}

/// The nearest ancestor of `p` (not `p` itself) that exists.
fn nearest_existing(p: &Path) -> Option<&Path> {
    p.ancestors()
        .skip(1)
        .map(or_dot)
        .find(|a| std::fs::symlink_metadata(a).is_ok())
}

/// A folder to create whose place `at` is taken by something that is not a folder.
fn not_a_folder(output: &Path, at: &Path) -> OutputError {
    OutputError::NotWritable {
        output: output.to_path_buf(),
        folder: at.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::NotADirectory,
            "exists and is not a folder",
        ),
    }
}

/// `/dev/stdout`, `/dev/stderr`, `/dev/fd/N`, `/proc/self/fd/N`: the process's own streams,
/// written through whatever they are open on.
fn is_own_stream(p: &Path) -> bool {
    let s = p.to_string_lossy();
    matches!(s.as_ref(), "/dev/stdout" | "/dev/stderr")
        || s.strip_prefix("/dev/fd/")
            .or_else(|| s.strip_prefix("/proc/self/fd/"))
            .is_some_and(|n| n.parse::<u32>().is_ok())
}

/// Opens a stream output for writing; a FIFO without a reader is an error rather than a wait
/// (on Linux, where `O_NONBLOCK` says so at the open).
fn open_stream(p: &Path, probe: bool) -> std::io::Result<std::fs::File> {
    let mut o = std::fs::OpenOptions::new();
    o.write(true);
    #[cfg(target_os = "linux")]
    if probe {
        use std::os::unix::fs::OpenOptionsExt;
        o.custom_flags(0o4000); // O_NONBLOCK
    }
    let _ = probe;
    o.open(p)
}

/// Whether a file can be made in `dir` (made and removed).
fn probe(dir: &Path) -> std::io::Result<()> {
    let p = dir.join(format!(".lpnn-write-check.{}.tmp", std::process::id()));
    std::fs::write(&p, b"")?;
    std::fs::remove_file(&p)
}

/// The same file: equal resolved paths, or (Unix) the same device and inode.
fn same_file(a: &Path, b: &Path) -> bool {
    if a == b {
        return true;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    false
}

impl Outputs {
    /// Checks `files` against each other and against `inputs` (every file the run reads),
    /// before any work. `folders` may be missing: they are created at the commit, and files
    /// inside them are checked against their nearest existing ancestor.
    pub fn check(
        inputs: &[PathBuf],
        files: &[PathBuf],
        folders: &[PathBuf],
    ) -> Result<Outputs, OutputError> {
        let ins: Vec<PathBuf> = inputs
            .iter()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()))
            .collect();
        let mut out = Outputs::default();
        for f in folders {
            match std::fs::symlink_metadata(f) {
                Ok(m) if m.is_dir() => {}
                Ok(m) if m.file_type().is_symlink() && f.is_dir() => {}
                Ok(_) => return Err(not_a_folder(f, f)),
                Err(_) => {
                    // Its nearest existing ancestor must be a folder (`level.glb/out` is not).
                    if let Some(a) = nearest_existing(f)
                        && !a.is_dir()
                    {
                        return Err(not_a_folder(f, a));
                    }
                    out.folders.push(f.clone());
                }
            }
        }
        let mut resolved: Vec<PathBuf> = Vec::new();
        for o in files {
            let output = o.clone();
            let name = match o.file_name() {
                Some(n) => n.to_owned(),
                None => return Err(OutputError::NotAFileName { output }),
            };
            let dir = folder_of(o);
            // The nearest existing ancestor of the folder, which must be one to create.
            let (real_dir, created) = match std::fs::canonicalize(&dir) {
                Ok(d) if d.is_dir() => (d, false),
                Ok(_) => {
                    return Err(OutputError::NoFolder {
                        output,
                        folder: dir,
                    });
                }
                Err(_) => {
                    // Inside a folder to create: its nearest existing ancestor was checked to
                    // be a folder above.
                    let planned = out.folders.iter().any(|f| dir.starts_with(f));
                    match (planned, nearest_existing(&dir).filter(|b| b.is_dir())) {
                        (true, Some(b)) => {
                            let rest = dir.strip_prefix(b).unwrap_or(&dir);
                            let real = std::fs::canonicalize(b).unwrap_or(b.to_path_buf());
                            if let Err(source) = probe(&real) {
                                return Err(OutputError::NotWritable {
                                    output,
                                    folder: real,
                                    source,
                                });
                            }
                            (real.join(rest), true)
                        }
                        _ => {
                            return Err(OutputError::NoFolder {
                                output,
                                folder: dir,
                            });
                        }
                    }
                }
            };
            let target = real_dir.join(&name);
            let meta = std::fs::symlink_metadata(o);
            // An input first: that is the reason to give, whatever else is wrong with it.
            let link = meta.as_ref().is_ok_and(|m| m.file_type().is_symlink());
            if !link && let Some(i) = ins.iter().position(|i| same_file(i, &target)) {
                return Err(OutputError::IsInput {
                    output,
                    input: inputs[i].clone(),
                });
            }
            let sink = match meta {
                Err(_) => Sink::File { target, old: None },
                Ok(m) if m.file_type().is_symlink() => {
                    let stream = is_own_stream(o)
                        || std::fs::metadata(o).is_ok_and(|t| !t.is_file() && !t.is_dir());
                    if !stream {
                        let target = std::fs::read_link(o).unwrap_or_default();
                        return Err(OutputError::Link { output, target });
                    }
                    Sink::Stream
                }
                Ok(m) if m.is_dir() => return Err(OutputError::IsFolder { output }),
                Ok(m) if m.is_file() => {
                    if m.permissions().readonly() {
                        return Err(OutputError::ReadOnly { output });
                    }
                    Sink::File {
                        target,
                        old: Some(m.permissions()),
                    }
                }
                Ok(_) => Sink::Stream,
            };
            let key = match &sink {
                Sink::File { target, .. } => target.clone(),
                Sink::Stream => o.clone(),
            };
            if let Some(j) = resolved.iter().position(|r| same_file(r, &key)) {
                return Err(OutputError::Twice {
                    output,
                    first: files[j].clone(),
                });
            }
            match &sink {
                Sink::Stream => {
                    if let Err(e) = open_stream(o, true) {
                        #[cfg(unix)]
                        if e.raw_os_error() == Some(6) {
                            // ENXIO: a FIFO with no reader.
                            return Err(OutputError::NoReader { output });
                        }
                        return Err(OutputError::NotWritable {
                            folder: dir,
                            output,
                            source: e,
                        });
                    }
                }
                // The temporary the commit will write, and a new output itself, made and
                // removed now: a folder that takes no file, or a name too long for the file
                // system, fails here rather than after the work.
                Sink::File { target, old } if !created => {
                    let mut tries = vec![temporary_path(target, std::process::id())];
                    if old.is_none() {
                        tries.push(target.clone());
                    }
                    for p in tries {
                        let made = std::fs::OpenOptions::new()
                            .write(true)
                            .create_new(true)
                            .open(&p);
                        match made {
                            Ok(_) => {
                                let _ = std::fs::remove_file(&p);
                            }
                            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                            Err(source) => {
                                return Err(OutputError::NotWritable {
                                    output,
                                    folder: real_dir,
                                    source,
                                });
                            }
                        }
                    }
                }
                Sink::File { .. } => {}
            }
            resolved.push(key);
            out.planned.push(Planned {
                path: o.clone(),
                sink,
                bytes: None,
            });
        }
        Ok(out)
    }

    /// The bytes of output `path` (as named to [`Outputs::check`]), written at the commit.
    pub fn set(&mut self, path: &Path, bytes: Vec<u8>) -> Result<(), OutputError> {
        match self.planned.iter_mut().find(|p| p.path == path) {
            Some(p) => {
                p.bytes = Some(bytes);
                Ok(())
            }
            None => Err(OutputError::NotChecked {
                output: path.to_path_buf(),
            }),
        }
    }

    /// Writes every output that was given bytes: all the files to temporaries, the streams
    /// directly, then the files renamed into place together. On failure no file has changed
    /// (streams may hold part of their bytes, as with any stream).
    pub fn commit(self) -> Result<(), OutputError> {
        let fail = |path: &Path, source| WriteError {
            path: path.to_path_buf(),
            source,
        };
        for f in &self.folders {
            std::fs::create_dir_all(f).map_err(|e| fail(f, e))?;
        }
        let pid = std::process::id();
        let mut temporaries: Vec<(PathBuf, &Path, &Path)> = Vec::new();
        let remove = |temporaries: &[(PathBuf, &Path, &Path)]| {
            let mut pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
            for (tmp, _, _) in temporaries {
                let _ = std::fs::remove_file(tmp);
                pending.retain(|p| p != tmp);
            }
        };
        {
            let mut pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
            for p in &self.planned {
                let (Sink::File { target, old }, Some(bytes)) = (&p.sink, &p.bytes) else {
                    continue;
                };
                remove_stale(target);
                let tmp = temporary_path(target, pid);
                pending.push(tmp.clone());
                temporaries.push((tmp.clone(), target, &p.path));
                let written = (|| {
                    let mut f = std::fs::File::create(&tmp)?;
                    f.write_all(bytes)?;
                    if let Some(m) = old {
                        f.set_permissions(m.clone())?;
                    }
                    f.sync_all()
                })();
                if let Err(e) = written {
                    drop(pending);
                    remove(&temporaries);
                    return Err(fail(&p.path, e).into());
                }
            }
        }
        // Streams outside the lock: a slow reader must not hold up an interrupt.
        for p in &self.planned {
            let (Sink::Stream, Some(bytes)) = (&p.sink, &p.bytes) else {
                continue;
            };
            let written = open_stream(&p.path, false).and_then(|mut f| {
                f.write_all(bytes)?;
                f.flush()
            });
            if let Err(e) = written {
                remove(&temporaries);
                return Err(fail(&p.path, e).into());
            }
        }
        let mut pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
        for (k, (tmp, target, path)) in temporaries.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, target) {
                for (t, _, _) in &temporaries[k..] {
                    let _ = std::fs::remove_file(t);
                }
                pending.retain(|p| !temporaries.iter().any(|(t, _, _)| t == p));
                return Err(fail(path, e).into());
            }
        }
        pending.retain(|p| !temporaries.iter().any(|(t, _, _)| t == p));
        Ok(())
    }
}

/// Temporary files being written now, so that an interrupted run can remove them
/// ([`remove_temporaries`], called from the binary's SIGINT/SIGTERM handler).
static PENDING: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Removes the temporary files of writes still in progress (on an interrupt). It waits while
/// [`Outputs::commit`] renames its files, so an interrupt leaves all of them old or all new.
pub fn remove_temporaries() {
    let pending = PENDING.lock().unwrap_or_else(|p| p.into_inner());
    for p in pending.iter() {
        let _ = std::fs::remove_file(p);
    }
}

/// The longest file name most file systems take, bytes.
const NAME_MAX: usize = 255;

/// The stem of the temporaries of `name`: the name itself, or for a name too long to carry
/// the suffix, its first bytes and a hash of the whole.
fn temporary_stem(name: &str) -> String {
    // ".{stem}.lpnn-{pid}.tmp": 1 + 6 + 10 + 4 bytes besides the stem.
    let room = NAME_MAX - 21;
    if name.len() <= room {
        return name.to_string();
    }
    // FNV-1a: stable across runs, so that stale temporaries are found again.
    let hash = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    let mut cut = room - 17;
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    format!("{}~{hash:016x}", &name[..cut])
}

/// The temporary sibling of `name` written by process `pid`: `.NAME.lpnn-PID.tmp`.
fn temporary_name(name: &str, pid: u32) -> String {
    format!(".{}.lpnn-{pid}.tmp", temporary_stem(name))
}

/// The temporary of `target` for process `pid`, beside it.
fn temporary_path(target: &Path, pid: u32) -> PathBuf {
    let name = target.file_name().unwrap_or_default().to_string_lossy();
    folder_of(target).join(temporary_name(&name, pid))
}

/// Removes temporaries of `target` left beside it by runs that no longer exist (killed hard).
fn remove_stale(target: &Path) {
    let dir = folder_of(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    let name = target.file_name().unwrap_or_default().to_string_lossy();
    let prefix = format!(".{}.lpnn-", temporary_stem(&name));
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

/// Writes one output as [`Outputs`] does: checked (no input to protect), then committed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let path = path.to_path_buf();
    let mut out = Outputs::check(&[], std::slice::from_ref(&path), &[])?;
    out.set(&path, bytes.to_vec())?;
    out.commit()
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
    timings: crate::chain::Timings,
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
    classify: crate::chain::classify::ClassifySettings,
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
        // A symlink to a file is refused, and neither it nor its target changes.
        let real = dir.path().join("real.json");
        std::fs::write(&real, b"old").unwrap();
        let link = dir.path().join("link.json");
        symlink(&real, &link).unwrap();
        let e = write_atomic(&link, b"new").unwrap_err();
        assert!(matches!(e, OutputError::Link { .. }), "{e}");
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&real).unwrap(), b"old");
        // A link to a device is a stream, written through.
        let null = dir.path().join("null");
        symlink("/dev/null", &null).unwrap();
        write_atomic(&null, b"gone").unwrap();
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

    #[cfg(unix)]
    #[test]
    fn outputs_are_checked_together_and_written_all_or_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let input = d.join("level.glb");
        std::fs::write(&input, b"scene").unwrap();
        let p = |n: &str| d.join(n);
        let check = |files: &[PathBuf]| Outputs::check(std::slice::from_ref(&input), files, &[]);
        // The input under another name: through "..", and as a hard link.
        let sub = d.join("sub");
        std::fs::create_dir(&sub).unwrap();
        let dotdot = sub.join("../level.glb");
        assert!(matches!(check(&[dotdot]), Err(OutputError::IsInput { .. })));
        std::fs::hard_link(&input, p("hard.glb")).unwrap();
        assert!(matches!(
            check(&[p("hard.glb")]),
            Err(OutputError::IsInput { .. })
        ));
        // Twice, through a different spelling.
        assert!(matches!(
            check(&[p("a.json"), sub.join("../a.json")]),
            Err(OutputError::Twice { .. })
        ));
        assert!(matches!(
            check(std::slice::from_ref(&sub)),
            Err(OutputError::IsFolder { .. })
        ));
        assert!(matches!(
            check(&[p("none/a.json")]),
            Err(OutputError::NoFolder { .. })
        ));
        // A stream that fails (a full device) leaves every file as it was.
        std::fs::write(p("a.json"), b"old a").unwrap();
        let files = [p("a.json"), PathBuf::from("/dev/full"), p("b.json")];
        let mut out = check(&files).unwrap();
        for f in &files {
            out.set(f, b"new".to_vec()).unwrap();
        }
        let e = out.commit().unwrap_err();
        assert!(e.to_string().contains("/dev/full"), "{e}");
        assert_eq!(std::fs::read(p("a.json")).unwrap(), b"old a");
        assert!(!p("b.json").exists());
        let left: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        // Folders to create are made at the commit, with every file in them.
        let made = d.join("new/deeper");
        let files = [made.join("x.csv"), made.join("pics/y.png")];
        let mut out = Outputs::check(&[], &files, &[made.clone(), made.join("pics")]).unwrap();
        assert!(!made.exists(), "nothing is made at the check");
        for f in &files {
            out.set(f, b"x".to_vec()).unwrap();
        }
        out.commit().unwrap();
        assert!(files.iter().all(|f| f.is_file()));
        // A folder to create under a file is refused at the check.
        let under_file = input.join("out");
        assert!(matches!(
            Outputs::check(
                &[],
                &[under_file.join("x.csv")],
                std::slice::from_ref(&under_file)
            ),
            Err(OutputError::NotWritable { .. })
        ));
        // A name the run did not check is refused.
        let mut out = check(&[p("c.json")]).unwrap();
        assert!(matches!(
            out.set(&p("d.json"), vec![]),
            Err(OutputError::NotChecked { .. })
        ));
    }

    #[test]
    fn temporary_names_fit_the_file_system() {
        for len in [1, 200, 234, 235, 255] {
            let name = "n".repeat(len);
            let t = temporary_name(&name, u32::MAX);
            assert!(t.len() <= NAME_MAX, "{len}: {}", t.len());
            // Distinct long names keep distinct temporaries.
            let other = format!("{}m", "n".repeat(len.saturating_sub(1)));
            if other != name {
                assert_ne!(t, temporary_name(&other, u32::MAX), "{len}");
            }
        }
        // Multi-byte characters are cut on a boundary.
        assert!(temporary_name(&"é".repeat(127), 1).len() <= NAME_MAX);
    }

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
                ("/provenance/samples", serde_json::json!(4_294_967_296u64)),
                "expected u32",
            ),
            (
                ("/provenance/bounces", serde_json::json!(1_000_000)),
                "provenance.bounces",
            ),
        ] {
            let mut v = base.clone();
            *v.pointer_mut(edit.0).unwrap() = edit.1;
            let e = parse(&v).expect_err(edit.0).to_string();
            assert!(e.contains(words), "{}: {e}", edit.0);
        }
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
    let bytes = lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES)
        .map_err(|e| fail("file", e.to_string()))?;
    parse_probes(path, &bytes, scene_bounds)
}

/// [`read_probes`] on bytes already read from `path` (the fuzz target `eval_probes` enters
/// here): a layout or a candidates file whose probes an evaluation can use, or why not.
pub fn parse_probes(
    path: &Path,
    bytes: &[u8],
    scene_bounds: (glam::DVec3, glam::DVec3),
) -> Result<ProbeFile, ReadError> {
    let fail = |part: &str, message: String| ReadError {
        path: path.to_path_buf(),
        part: part.to_string(),
        message,
    };
    let format = serde_json::from_slice::<serde_json::Value>(bytes)
        .map_err(|e| fail("file", format!("not JSON: {e}")))?["format"]
        .clone();
    if format != lpnn_core::layout::FORMAT {
        return parse_candidates(path, bytes);
    }
    let layout =
        lpnn_core::layout::Layout::from_json(bytes).map_err(|e| fail("layout", e.to_string()))?;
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
    let bytes =
        lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES).map_err(|e| {
            ReadError {
                path: path.to_path_buf(),
                part: "file".into(),
                message: e.to_string(),
            }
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
    use lpnn_core::sphere::{MAX_BOUNCES, MAX_SAMPLES};
    // Counts are checked as the u64 they are written as: 2^32 samples must not wrap to 0.
    let samples = v["settings"]["samples"]
        .as_u64()
        .ok_or_else(|| fail("settings.samples", "missing or not a whole number".into()))?;
    if !(1..=MAX_SAMPLES as u64).contains(&samples) {
        return Err(fail(
            "settings.samples",
            format!("is {samples}: a bake takes 1 to {MAX_SAMPLES} directions per probe"),
        ));
    }
    let bounces = v["settings"]["bounces"]
        .as_u64()
        .ok_or_else(|| fail("settings.bounces", "missing or not a whole number".into()))?;
    if bounces > MAX_BOUNCES as u64 {
        return Err(fail(
            "settings.bounces",
            format!("is {bounces}: a bake follows at most {MAX_BOUNCES}"),
        ));
    }
    let (samples, bounces) = (samples as u32, bounces as u32);
    let origin = vec3("lattice.origin", &v["lattice"]["origin"])?;
    if origin.abs().max_element() > lpnn_core::layout::MAX_COORDINATE {
        return Err(fail(
            "lattice.origin",
            format!(
                "lies beyond {:e} m of the origin",
                lpnn_core::layout::MAX_COORDINATE
            ),
        ));
    }
    let spacing = num("lattice.spacing", &v["lattice"]["spacing"])?;
    let max_extent = crate::scene::import::MAX_EXTENT;
    if !(spacing.is_finite() && spacing > 0.0 && spacing <= max_extent) {
        return Err(fail(
            "lattice.spacing",
            format!("is {spacing} m: a lattice's spacing is above 0 and at most {max_extent:e} m"),
        ));
    }
    let dims = vec3("lattice.dims", &v["lattice"]["dims"])?;
    if dims.min_element() < 1.0 || dims.fract() != glam::DVec3::ZERO {
        return Err(fail(
            "lattice.dims",
            format!("is {dims}: a lattice has a whole number of at least 1 candidates per axis"),
        ));
    }
    let size = (dims - glam::DVec3::ONE) * spacing;
    if size.max_element() > max_extent {
        return Err(fail(
            "lattice",
            format!(
                "spans {:e} m, beyond the {max_extent:e} m a scene may span",
                size.max_element()
            ),
        ));
    }
    let half = glam::DVec3::splat(spacing * 0.5);
    let bounds = (origin - half, origin + size + half);
    let list = v["candidates"]
        .as_array()
        .ok_or_else(|| fail("candidates", "missing".into()))?;
    let (mut positions, mut sh) = (Vec::new(), Vec::new());
    for (i, c) in list.iter().enumerate() {
        if c["class"] != "free" {
            continue;
        }
        let at = format!("candidates[{i}].position");
        let position = vec3(&at, &c["position"])?;
        if let Some(why) = lpnn_core::layout::check_probe(&position.to_array(), &[]) {
            return Err(fail(&at, why));
        }
        positions.push(position);
        let part = format!("candidates[{i}].sh");
        let a = c["sh"]
            .as_array()
            .filter(|a| a.len() == 27)
            .ok_or_else(|| fail(&part, "expected 27 numbers".into()))?;
        let mut flat = [0.0f32; 27];
        for (k, x) in a.iter().enumerate() {
            flat[k] = num(&part, x)? as f32;
        }
        if let Some(why) = lpnn_core::layout::check_probe(&[], &flat) {
            return Err(fail(&part, why));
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

/// `lpnn bake`'s files: the layout (JSON) and, optionally, the scene with the layout in its
/// extras, checked before any work ([`Outputs::check`]) and written together.
pub struct LayoutFiles {
    outputs: Outputs,
    out: PathBuf,
    gltf: Option<(PathBuf, GltfFormat)>,
}

/// Why `lpnn bake`'s files cannot be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LayoutFilesError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{}: name a .glb (binary glTF) or a .gltf (JSON glTF) file", .0.display())]
    GltfName(PathBuf),
    #[error(transparent)]
    Scene(#[from] ReadError),
}

impl LayoutFiles {
    /// Checks `out` and `gltf_out` against the run's `inputs` and each other.
    pub fn check(
        inputs: &[PathBuf],
        out: &Path,
        gltf_out: Option<&Path>,
    ) -> Result<LayoutFiles, LayoutFilesError> {
        let mut files = vec![out.to_path_buf()];
        files.extend(gltf_out.map(Path::to_path_buf));
        let outputs = Outputs::check(inputs, &files, &[])?;
        let gltf = match gltf_out {
            Some(g) => Some((
                g.to_path_buf(),
                GltfFormat::from_path(g).ok_or_else(|| LayoutFilesError::GltfName(g.into()))?,
            )),
            None => None,
        };
        Ok(LayoutFiles {
            outputs,
            out: out.to_path_buf(),
            gltf,
        })
    }

    /// Writes the layout's JSON and, if asked, `scene` (read with `options`) with it embedded.
    pub fn write(
        mut self,
        layout_json: Vec<u8>,
        scene: &Path,
        options: crate::scene::import::ImportOptions,
    ) -> Result<(), LayoutFilesError> {
        if let Some((g, format)) = &self.gltf {
            let bytes = gltf_with_layout(scene, &layout_json, *format, options)?;
            self.outputs.set(g, bytes)?;
        }
        self.outputs.set(&self.out, layout_json)?;
        Ok(self.outputs.commit()?)
    }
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
    options: crate::scene::import::ImportOptions,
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
    use crate::scene::import::{Limit, error::Part};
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
                _ => Limit::Whole(crate::scene::import::MAX_IMAGE_FILE),
            };
            let data = match uri {
                Some(u) if u.starts_with("data:") => continue,
                Some(u) => crate::scene::import::read_scene_uri(scene, &u, part(i), limit, options)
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
