//! `lpnn preview`: a small path-traced picture of the imported scene, written as PNG.

use crate::backend::open::Choice;
use crate::io::Outputs;
use crate::job::error::RunError;
use crate::job::options::SceneOptions;
use crate::trace::preview::{PreviewOptions, render_png};
use lpnn_core::progress::Progress;
use std::path::PathBuf;

/// The scene, the picture and the PNG to write.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct PreviewJob {
    #[cfg_attr(feature = "clap", command(flatten))]
    pub scene: SceneOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub picture: PreviewOptions,
    /// Output PNG.
    #[cfg_attr(feature = "clap", arg(long))]
    pub out: PathBuf,
}

impl PreviewJob {
    /// Checks the output, imports the scene, renders on the CPU and writes the PNG.
    pub fn run(&self, progress: &Progress) -> Result<(), RunError> {
        if !self
            .out
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            return Err(RunError::NotPng(self.out.clone()));
        }
        self.scene.one_lighting("preview")?;
        let source = self.scene.source()?;
        let mut outputs =
            Outputs::check(&source.files_read(), std::slice::from_ref(&self.out), &[])?;
        let settings = self
            .picture
            .settings(self.scene.bounces.unwrap_or(2), self.scene.seed);
        let level = source.load(Choice::Cpu, progress)?;
        outputs.set(&self.out, render_png(&level.tracer(), &settings, progress)?)?;
        Ok(outputs.commit()?)
    }
}
