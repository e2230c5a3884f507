//! An ONNX scoring model: input `[1, N, 30]` raw features, output `[1, N, 1]` scores; lpnn's
//! own models also read the candidates' positions (`positions`, float32 `[1, N, 3]`, metres)
//! and each one's `K` nearest others (`neighbors`, int64 `[1, N, K]`, the rule of
//! [`lpnn_core::neighbors`]), which the scorer computes from the positions.
//!
//! lpnn's own models name their feature layout in the ONNX metadata ([`META_LAYOUT`],
//! [`META_LAYOUT_VERSION`]) and normalize the raw features inside the graph, so the scorer
//! feeds the chain's features as they are. The published prototype's model (input `pts`, output
//! `conv1d_6`, no metadata) is recognised by its input name and runs on the same raw features,
//! which is its own convention (it was trained on Unity's values, near 1, unnormalized).

use crate::runtime::{RuntimeError, environment};
use lpnn_core::features::{FEATURES, FeatureLayout, FeatureVector};
use lpnn_core::neighbors;
use sha2::{Digest, Sha256};
use std::path::Path;
use std::sync::Mutex;

/// Metadata key of the feature layout's name.
pub const META_LAYOUT: &str = "lpnn.feature_layout";
/// Metadata key of the feature layout's version.
pub const META_LAYOUT_VERSION: &str = "lpnn.feature_layout_version";
/// Metadata key of the SHA-256 of the training data's manifest.
pub const META_DATASET: &str = "lpnn.dataset_manifest_sha256";
/// Metadata key of the trainer's version.
pub const META_TRAINER: &str = "lpnn.trainer_version";

/// A model that cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error("{name}")]
    Read {
        name: String,
        source: lpnn_core::files::InputError,
    },
    #[error("{name}: not a loadable ONNX model: {detail}")]
    NotOnnx { name: String, detail: String },
    #[error(
        "{name}: the model's feature layout is {found}, the chain computes {expected}; retrain it on this layout or pass a model made for it"
    )]
    Layout {
        name: String,
        found: String,
        expected: String,
    },
    #[error(
        "{name}: declares no feature layout (metadata {META_LAYOUT}) and is not the prototype's model (input `pts`); refused"
    )]
    NoLayout { name: String },
    #[error(
        "{name}: input {input} has shape {shape}, expected [1 or dynamic, dynamic N, {FEATURES}]"
    )]
    InputShape {
        name: String,
        input: String,
        shape: String,
    },
    #[error("{name}: inference failed: {detail}")]
    Run { name: String, detail: String },
    #[error("{name}: given {positions} positions for {features} candidates")]
    Positions {
        name: String,
        positions: usize,
        features: usize,
    },
    #[error("{name}: returned {got} scores for {expected} candidates")]
    OutputShape {
        name: String,
        got: usize,
        expected: usize,
    },
}

/// How a model reads its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Convention {
    /// lpnn's: metadata names the layout; normalization inside the graph.
    Lpnn,
    /// The published prototype's: raw features, no metadata.
    Prototype,
}

/// What a model is, for the layout's provenance.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ModelInfo {
    /// The file name (or `lpnn.onnx (built in)`).
    pub name: String,
    /// SHA-256 of the model's bytes, hex.
    pub sha256: String,
    pub convention: Convention,
    /// `name v<version>` of the feature layout it reads.
    pub feature_layout: String,
    /// Training data's manifest hash and trainer version, where the metadata has them.
    pub dataset_manifest_sha256: Option<String>,
    pub trainer_version: Option<String>,
    /// How many nearest neighbours of each candidate it reads (`None`: features alone).
    pub neighbors: Option<usize>,
}

/// A loaded model.
pub struct Model {
    session: Mutex<ort::session::Session>,
    input: String,
    pub info: ModelInfo,
}

/// Names of the inputs of lpnn's models with neighbourhood inputs, in order.
pub const INPUT_FEATURES: &str = "features";
pub const INPUT_POSITIONS: &str = "positions";
pub const INPUT_NEIGHBORS: &str = "neighbors";

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Trainer versions (`lpnn.trainer_version`) whose graphs give the same bits on any number of
/// intra-op threads; `lpnn-train-1` used onnxruntime's `Log`. (2 built its logarithm from exact
/// operations; 3 has fourth roots instead, and the neighbourhood inputs.)
pub const EXACT_EXPORTS: &[&str] = &["lpnn-train-2", "lpnn-train-3"];

impl Model {
    /// Loads the model file at `path`, to run on `threads` intra-op threads (see
    /// [`Model::from_bytes`]).
    pub fn from_file(path: &Path, threads: usize) -> Result<Model, ModelError> {
        let name = path.display().to_string();
        // A regular file only (a FIFO would block forever), of at most 4 GiB.
        let bytes = lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES).map_err(
            |source| ModelError::Read {
                name: name.clone(),
                source,
            },
        )?;
        Model::from_bytes(&bytes, &name, threads)
    }

    /// Loads a model from its bytes; `name` names it in messages and provenance.
    ///
    /// onnxruntime runs the graph on `threads` intra-op threads (one inter-op). lpnn promises
    /// the same bits whatever `--threads` is, and onnxruntime keeps it for the shipped model:
    /// its matrix products split outputs, not sums, its maximum and minimum are exact, and the
    /// normalization uses square roots, which are correctly rounded, where a logarithm would
    /// not be (onnxruntime's `Log` has a vector body and a scalar tail that differ in the last
    /// bit, and where the tail falls depends on the split; see `models/train/train.py`). A
    /// test checks 1 thread against 2 on 50,000 points. Models from other exporters
    /// ([`EXACT_EXPORTS`] names ours) run on one thread: a transcendental operator may differ
    /// by an ulp between thread counts.
    pub fn from_bytes(bytes: &[u8], name: &str, threads: usize) -> Result<Model, ModelError> {
        let env = environment()?;
        let not_onnx = |detail: String| ModelError::NotOnnx {
            name: name.to_string(),
            detail,
        };
        let open = |threads: usize| {
            ort::session::Session::builder(env)
                .map_err(|e| not_onnx(e.to_string()))?
                .with_intra_threads(threads)
                .map_err(|e| not_onnx(e.to_string()))?
                .with_inter_threads(1)
                .map_err(|e| not_onnx(e.to_string()))?
                .commit_from_memory(bytes)
                .map_err(|e| not_onnx(e.to_string()))
        };
        let mut session = open(threads.max(1))?;
        let meta = session.metadata().map_err(|e| not_onnx(e.to_string()))?;
        let layout = meta.custom(META_LAYOUT);
        let version = meta.custom(META_LAYOUT_VERSION);
        let dataset = meta.custom(META_DATASET);
        let trainer = meta.custom(META_TRAINER);
        drop(meta);
        // Only our exporter's graphs are known to keep their bits on any split: any other model
        // (the prototype's sigmoid, a user's graph) runs on one thread.
        if threads > 1
            && !trainer
                .as_deref()
                .is_some_and(|t| EXACT_EXPORTS.contains(&t))
        {
            session = open(1)?;
        }
        let shape_of = |o: &ort::value::Outlet| {
            o.dtype()
                .tensor_shape()
                .map(|s| s.iter().copied().collect::<Vec<i64>>())
        };
        let neighbors = match session.inputs() {
            [_] => None,
            [f, p, nb]
                if (f.name(), p.name(), nb.name())
                    == (INPUT_FEATURES, INPUT_POSITIONS, INPUT_NEIGHBORS) =>
            {
                let p_shape = shape_of(p);
                let nb_shape = shape_of(nb);
                let nb_int = nb.dtype().tensor_type() == Some(ort::value::TensorElementType::Int64);
                let point_dims = |s: &[i64]| s.len() == 3 && (s[0] == 1 || s[0] < 0) && s[1] < 0;
                match (&p_shape, &nb_shape) {
                    (Some(ps), Some(ns))
                        if point_dims(ps)
                            && ps[2] == 3
                            && point_dims(ns)
                            && ns[2] > 0
                            && nb_int =>
                    {
                        Some(ns[2] as usize)
                    }
                    _ => {
                        return Err(not_onnx(format!(
                            "inputs positions {p_shape:?} and neighbors {nb_shape:?} (int64: \
                             {nb_int}), expected float32 [1, N, 3] and int64 [1, N, K]"
                        )));
                    }
                }
            }
            other => {
                return Err(not_onnx(format!(
                    "inputs {:?}, expected one (the features) or {INPUT_FEATURES}, \
                     {INPUT_POSITIONS}, {INPUT_NEIGHBORS}",
                    other.iter().map(|i| i.name()).collect::<Vec<_>>()
                )));
            }
        };
        let input = &session.inputs()[0];
        let input_name = input.name().to_string();
        let expected = FeatureLayout::LPNN_UNITY_30_V1;
        let expected_s = format!("{} v{}", expected.name, expected.version);
        let convention = match (&layout, input_name.as_str()) {
            (Some(l), _) => {
                let found = format!("{} v{}", l, version.as_deref().unwrap_or("?"));
                if found != expected_s {
                    return Err(ModelError::Layout {
                        name: name.to_string(),
                        found,
                        expected: expected_s,
                    });
                }
                Convention::Lpnn
            }
            (None, "pts") => Convention::Prototype,
            (None, _) => {
                return Err(ModelError::NoLayout {
                    name: name.to_string(),
                });
            }
        };
        let shape = shape_of(input);
        let ok = matches!(&shape, Some(s) if s.len() == 3 && (s[0] == 1 || s[0] < 0) && s[1] < 0 && s[2] == FEATURES as i64);
        if !ok {
            return Err(ModelError::InputShape {
                name: name.to_string(),
                input: input_name,
                shape: format!("{shape:?}"),
            });
        }
        if session.outputs().len() != 1 {
            return Err(not_onnx(format!(
                "{} outputs, expected one",
                session.outputs().len()
            )));
        }
        Ok(Model {
            session: Mutex::new(session),
            input: input_name,
            info: ModelInfo {
                name: name.to_string(),
                sha256: hex(&Sha256::digest(bytes)),
                convention,
                feature_layout: expected_s,
                dataset_manifest_sha256: dataset,
                trainer_version: trainer,
                neighbors,
            },
        })
    }

    /// One score per candidate (higher: more important), from the candidates' features and
    /// their positions (world metres, read only by models with neighbourhood inputs).
    pub fn score(
        &self,
        features: &[FeatureVector],
        positions: &[[f32; 3]],
    ) -> Result<Vec<f32>, ModelError> {
        let n = features.len();
        let run_err = |detail: String| ModelError::Run {
            name: self.info.name.clone(),
            detail,
        };
        if positions.len() != n {
            return Err(ModelError::Positions {
                name: self.info.name.clone(),
                positions: positions.len(),
                features: n,
            });
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let data: Vec<f32> = features.iter().flatten().copied().collect();
        let tensor = ort::value::Tensor::from_array(([1usize, n, FEATURES], data))
            .map_err(|e| run_err(e.to_string()))?;
        let mut inputs = ort::inputs![self.input.as_str() => tensor];
        if let Some(k) = self.info.neighbors {
            let nb: Vec<i64> = neighbors::nearest(positions, k)
                .into_iter()
                .map(i64::from)
                .collect();
            let p = ort::value::Tensor::from_array(([1usize, n, 3], positions.concat()))
                .map_err(|e| run_err(e.to_string()))?;
            let nb = ort::value::Tensor::from_array(([1usize, n, k], nb))
                .map_err(|e| run_err(e.to_string()))?;
            inputs.push((INPUT_POSITIONS.into(), p.into()));
            inputs.push((INPUT_NEIGHBORS.into(), nb.into()));
        }
        let mut session = self.session.lock().unwrap_or_else(|e| e.into_inner());
        let outputs = session.run(inputs).map_err(|e| run_err(e.to_string()))?;
        let (_, scores) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| run_err(e.to_string()))?;
        if scores.len() != n {
            return Err(ModelError::OutputShape {
                name: self.info.name.clone(),
                got: scores.len(),
                expected: n,
            });
        }
        Ok(scores.to_vec())
    }
}
