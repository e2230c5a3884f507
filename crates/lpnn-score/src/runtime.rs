//! Finding and loading onnxruntime's shared library, once per process.
//!
//! A program that ships the library where it likes says where, before its first model:
//! [`set_library`] (no environment variable needed: edition 2024 makes setting one from code
//! `unsafe`).
//!
//! ort's own download feature reaches a host we cannot, so ort is built with `load-dynamic` and
//! the library comes from onnxruntime's PyPI wheel, which `scripts/setup.sh` unpacks into
//! `.tools/onnxruntime/` of the repository. Looked for, in order: `ORT_DYLIB_PATH` when set;
//! `libonnxruntime.so` beside the executable, or in `../lib` from it (an installed layout);
//! the repository's `.tools/onnxruntime/` as it was when this crate was built (so `cargo run`
//! and the tests work from any folder without a setting).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The onnxruntime version the setup installs and ort's `api-31` feature expects.
pub const ORT_VERSION: &str = "1.31.1";

/// File name of the library on this platform.
const LIB_NAME: &str = if cfg!(target_os = "windows") {
    "onnxruntime.dll"
} else if cfg!(target_os = "macos") {
    "libonnxruntime.dylib"
} else {
    "libonnxruntime.so"
};

/// onnxruntime could not be loaded.
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "cannot load onnxruntime's library ({detail}); looked at {}. Point the scorer at a \
     libonnxruntime.so of version {ORT_VERSION} or newer (runtime::set_library, or the \
     environment variable ORT_DYLIB_PATH). Methods that do not score (greedy, uniform, random, \
     geometric, dense) work without it",
    tried.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
)]
pub struct RuntimeError {
    pub tried: Vec<PathBuf>,
    pub detail: String,
}

/// The library [`set_library`] chose, if any.
static CHOSEN: OnceLock<PathBuf> = OnceLock::new();

/// Loads onnxruntime from `path` (and nowhere else) when the first model is loaded. Call it
/// before any model: once the library is loaded, or a path was chosen, it is an error.
pub fn set_library(path: &Path) -> Result<(), RuntimeError> {
    let refuse = |detail: &str| RuntimeError {
        tried: vec![path.to_path_buf()],
        detail: detail.into(),
    };
    if ENV.get().is_some() {
        return Err(refuse(
            "onnxruntime is already loaded in this process: choose its library before the first model",
        ));
    }
    CHOSEN
        .set(path.to_path_buf())
        .map_err(|_| refuse("a library was already chosen for this process"))
}

/// The places looked at, in order: the library [`set_library`] chose, else the list above.
pub fn candidates() -> Vec<PathBuf> {
    if let Some(p) = CHOSEN.get() {
        return vec![p.clone()];
    }
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        return vec![PathBuf::from(p)];
    }
    let mut out = Vec::new();
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        out.push(dir.join(LIB_NAME));
        out.push(dir.join("../lib").join(LIB_NAME));
    }
    out.push(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../.tools/onnxruntime")
            .join(LIB_NAME),
    );
    out
}

static ENV: OnceLock<Result<ort::environment::Environment, RuntimeError>> = OnceLock::new();

/// The process's onnxruntime environment, loading the library on first use.
pub fn environment() -> Result<&'static ort::environment::Environment, RuntimeError> {
    ENV.get_or_init(|| {
        let tried = candidates();
        let Some(path) = tried.iter().find(|p| p.is_file()) else {
            return Err(RuntimeError {
                tried,
                detail: "no such file".into(),
            });
        };
        let fail = |detail: String| RuntimeError {
            tried: vec![path.clone()],
            detail,
        };
        let builder = ort::init_from(path).map_err(|e| fail(e.to_string()))?;
        builder
            .with_name("lpnn")
            .with_telemetry(false)
            .build()
            .map_err(|e| fail(e.to_string()))
    })
    .as_ref()
    .map_err(Clone::clone)
}
