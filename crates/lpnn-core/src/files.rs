//! Reading an input file: regular files only, within a size limit.
//!
//! Every input lpnn reads by name (a scene, its buffers and images, an environment map, a model,
//! a layout) goes through [`read_input`]. A FIFO named as an input would block the run forever
//! on its open, a device such as `/dev/zero` would be read forever, and a folder cannot be
//! read: all three are refused before anything is opened, after following symbolic links.

use std::io::Read;
use std::path::Path;

/// The largest input file read whole (4 GiB): beyond it a scene, map, model or layout is
/// surely not one, and reading it would exhaust memory before any message.
pub const MAX_INPUT_BYTES: u64 = 1 << 32;

/// An input that cannot be read. Its message is complete without the path; callers name the
/// file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    #[error("cannot read")]
    Io(#[source] std::io::Error),
    #[error("is a folder, not a file")]
    Folder,
    #[error("is not a regular file ({0}): lpnn reads its inputs from files only")]
    NotRegular(&'static str),
    #[error("has {len} bytes, more than the {limit} an input may have")]
    TooLarge { len: u64, limit: u64 },
}

/// Why an input is not a regular file, or `None` when it is one. Symbolic links are followed.
pub fn not_regular(path: &Path) -> Option<InputError> {
    match std::fs::metadata(path) {
        Err(e) => Some(InputError::Io(e)),
        Ok(m) if m.is_file() => None,
        Ok(m) if m.is_dir() => Some(InputError::Folder),
        Ok(m) => Some(InputError::NotRegular(kind_of(&m))),
    }
}

/// What kind of non-regular file `m` describes, in words.
fn kind_of(m: &std::fs::Metadata) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = m.file_type();
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    let _ = m;
    "a special file"
}

/// The bytes of the regular file at `path`, at most `limit` of them (an error beyond).
pub fn read_input(path: &Path, limit: u64) -> Result<Vec<u8>, InputError> {
    if let Some(why) = not_regular(path) {
        return Err(why);
    }
    let f = std::fs::File::open(path).map_err(InputError::Io)?;
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    if len > limit {
        return Err(InputError::TooLarge { len, limit });
    }
    let mut out = Vec::with_capacity(len as usize);
    // take(limit + 1): a file that grows while it is read is still bounded.
    f.take(limit + 1)
        .read_to_end(&mut out)
        .map_err(InputError::Io)?;
    if out.len() as u64 > limit {
        return Err(InputError::TooLarge {
            len: out.len() as u64,
            limit,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_are_read() {
        let dir = std::env::temp_dir().join(format!("lpnn-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("a.bin");
        std::fs::write(&f, b"abc").unwrap();
        assert_eq!(read_input(&f, 3).unwrap(), b"abc");
        let e = read_input(&f, 2).unwrap_err().to_string();
        assert!(e.contains("more than the 2"), "{e}");
        let e = read_input(&dir, 10).unwrap_err().to_string();
        assert!(e.contains("folder"), "{e}");
        let e = read_input(&dir.join("missing"), 10)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cannot read"), "{e}");
        #[cfg(unix)]
        {
            // /dev/zero would be read forever.
            let e = read_input(Path::new("/dev/zero"), 10)
                .unwrap_err()
                .to_string();
            assert!(e.contains("device"), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
