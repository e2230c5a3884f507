//! File formats and writes, one file each: outputs written all-or-nothing ([`mod@write`]), the
//! `.npy` codec ([`npy`]), the candidates file ([`candidates`]), the probes of a layout or a
//! candidates file ([`probes`], read as a [`probe_file::ProbeFile`]; a layout in any of its
//! forms by [`read_layout`]), and the scene with its layout embedded ([`gltf`]).

pub mod candidates;
pub mod gltf;
pub mod npy;
pub mod probe_file;
pub mod probes;
pub mod write;

pub use candidates::{candidates_files, read_candidates};
pub use gltf::{GltfFormat, LayoutFiles, LayoutFilesError, gltf_with_layout, layout_in_gltf};
pub use npy::{npy_f32, read_npy_f32, read_npy_i64};
pub use probe_file::{ProbeFile, ReadError};
pub use probes::{parse_layout, parse_probes, read_layout, read_probes};
pub use write::{OutputError, Outputs, WriteError, remove_temporaries, write_atomic};
