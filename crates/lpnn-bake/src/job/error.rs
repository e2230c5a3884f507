//! [`RunError`]: why a run of one of the library's jobs ([`crate::Bake`], `lpnn features`,
//! `eval`, `compare`, `preview`) failed. One type for them all; each variant keeps its cause as
//! [`std::error::Error::source`] or is transparent over it.

use crate::backend::open::OpenError;
use crate::chain::ChainError;
use crate::io::{OutputError, ReadError};
use crate::job::JobError;
use crate::job::level::LevelError;
use crate::job::options::OptionError;
use crate::job::plots::PlotError;
use crate::trace::preview::PreviewError;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    #[error(transparent)]
    Options(#[from] OptionError),
    #[error(transparent)]
    Level(#[from] LevelError),
    #[error("no backend to bake on")]
    Backend(#[from] OpenError),
    /// The chain failed (candidates, radiance, features).
    #[error(transparent)]
    Chain(#[from] ChainError),
    /// The job failed (placement, evaluation points, the report).
    #[error(transparent)]
    Job(#[from] JobError),
    /// [`crate::Bake`]'s settings, refused before the import.
    #[error("the bake's settings")]
    Settings(#[source] ChainError),
    /// [`crate::Bake`]'s method, target or bake.
    #[error("the bake failed")]
    Bake(#[source] JobError),
    #[error("the scorer's model cannot be loaded")]
    Method(#[source] Box<dyn std::error::Error + Send + Sync>),
    #[error("{threads} threads: the pool could not start")]
    Threads {
        threads: usize,
        #[source]
        source: rayon::ThreadPoolBuildError,
    },
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Preview(#[from] PreviewError),
    #[error("R_t {rt}")]
    Rt {
        rt: f64,
        #[source]
        source: lpnn_core::select::SelectError,
    },
    #[error("{}: preview writes PNG; name the file .png", .0.display())]
    NotPng(PathBuf),
}

/// Whether `e` is an import refused because a URI names a file outside the scene's folder
/// ([`crate::scene::import::ImportOptions::allow_outside_folder`] would read it), for a caller
/// to say how to allow it. It looks inside the transparent wrappers ([`RunError`],
/// [`LevelError`]), which forward their source past the import error.
pub fn is_outside_folder(e: &(dyn std::error::Error + 'static)) -> bool {
    use crate::scene::import::error::ImportError;
    let import = match e.downcast_ref::<RunError>() {
        Some(RunError::Level(LevelError::Import(i))) => Some(i),
        _ => match e.downcast_ref::<LevelError>() {
            Some(LevelError::Import(i)) => Some(i),
            _ => e.downcast_ref::<ImportError>(),
        },
    };
    import.is_some_and(|i| i.outside_folder)
}
