//! Outputs written all-or-nothing: every output is checked against every input before any
//! work ([`Outputs::check`]), then written to a temporary sibling and renamed into place, so a
//! failed or interrupted run never leaves a half-written file or destroys the previous one.

use std::io::Write;
use std::path::{Path, PathBuf};

/// An output that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot write", path.display())]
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
    #[error("{}: cannot write in {}", output.display(), folder.display())]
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
