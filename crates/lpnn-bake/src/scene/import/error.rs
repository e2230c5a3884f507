//! Import errors: the file and the part of it that is wrong.

use std::fmt;
use std::path::PathBuf;

/// The part of a glTF file an error is about.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Part {
    /// The file as a whole (reading, GLB container, JSON syntax).
    File,
    /// A JSON path, as the validator reports it (`meshes[0].primitives[1].indices`).
    Json(String),
    /// A required extension.
    Extension(String),
    Buffer(usize),
    BufferView(usize),
    Accessor(usize),
    Image(usize),
    Node(usize),
    Primitive {
        mesh: usize,
        primitive: usize,
    },
    /// The scene as a whole (no triangles, no scene).
    Scene,
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Part::File => write!(f, "file"),
            Part::Json(p) => write!(f, "{p}"),
            Part::Extension(e) => write!(f, "extension {e}"),
            Part::Buffer(i) => write!(f, "buffer {i}"),
            Part::BufferView(i) => write!(f, "bufferView {i}"),
            Part::Accessor(i) => write!(f, "accessor {i}"),
            Part::Image(i) => write!(f, "image {i}"),
            Part::Node(i) => write!(f, "node {i}"),
            Part::Primitive { mesh, primitive } => write!(f, "mesh {mesh} primitive {primitive}"),
            Part::Scene => write!(f, "scene"),
        }
    }
}

/// A glTF file that cannot be imported.
#[derive(Debug, thiserror::Error)]
#[error("{}: {part}: {message}", file.display())]
pub struct ImportError {
    pub file: PathBuf,
    pub part: Part,
    pub message: String,
    /// A URI named a file outside the scene's folder, which
    /// [`super::ImportOptions::allow_outside_folder`] would read.
    pub outside_folder: bool,
}
