//! The scorer against the trainer's onnxruntime, its determinism, and the models it refuses.

use lpnn_core::features::FeatureVector;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::select::SelectRule;
use lpnn_score::{Convention, Lpnn, Model, ModelError};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A little-endian f32 `.npy` as (shape, data).
fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    lpnn_bake::output::read_npy_f32(&b).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parity_input() -> Vec<FeatureVector> {
    let (shape, data) = read_npy(&root().join("models/parity/input.npy"));
    assert_eq!(shape[1], 30);
    data.chunks_exact(30)
        .map(|c| c.try_into().unwrap())
        .collect()
}

#[test]
fn rust_scores_equal_the_trainers_onnxruntime_scores() {
    let features = parity_input();
    let (_, expected) = read_npy(&root().join("models/parity/scores.npy"));
    let model = Lpnn::builtin(SelectRule::Spread, 1).unwrap().model;
    assert_eq!(model.info.convention, Convention::Lpnn);
    assert_eq!(model.info.feature_layout, "lpnn-unity-30 v1");
    assert!(model.info.dataset_manifest_sha256.is_some() && model.info.trainer_version.is_some());
    let got = model.score(&features).unwrap();
    assert_eq!(got.len(), expected.len());
    let worst = got
        .iter()
        .zip(&expected)
        .map(|(a, b)| ((a - b).abs() / b.abs().max(1.0)) as f64)
        .fold(0.0, f64::max);
    assert!(worst <= 1e-5, "worst relative difference {worst:e}");
    // Not a constant: the scores rank the candidates.
    let (lo, hi) = got
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), s| (a.min(*s), b.max(*s)));
    assert!(hi - lo > 0.1, "{lo}..{hi}");
}

#[test]
fn scores_are_the_same_bits_on_one_and_two_threads_and_in_any_cloud_size() {
    let features = parity_input();
    let one = Model::from_file(&root().join("models/lpnn.onnx"), 1).unwrap();
    let two = Model::from_file(&root().join("models/lpnn.onnx"), 2).unwrap();
    let a = one.score(&features).unwrap();
    let b = two.score(&features).unwrap();
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    // 50k distinct points: onnxruntime's Log gave one of them another last bit on 2 threads.
    let many: Vec<FeatureVector> = (0..50_000)
        .map(|i| {
            let mut f = features[i % features.len()];
            f[0] *= 1.0 + i as f32 * 1e-6;
            f[26] = (i % 97) as f32 / 96.0;
            f
        })
        .collect();
    let (a2, b2) = (one.score(&many).unwrap(), two.score(&many).unwrap());
    let differ = a2
        .iter()
        .zip(&b2)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(differ, 0, "scores that differ between 1 and 2 threads");
    // A 4x larger cloud of the same points: the pooled context is the same, so are the scores
    // up to rounding of the mean.
    let big: Vec<FeatureVector> = (0..4).flat_map(|_| features.iter().copied()).collect();
    let c = two.score(&big).unwrap();
    for (x, y) in a.iter().zip(&c) {
        assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0), "{x} {y}");
    }
    assert!(one.score(&[]).unwrap().is_empty());
}

#[test]
fn a_model_sees_the_features_in_order() {
    // sum.onnx scores each candidate by the sum of its 30 features.
    let m = Model::from_file(&root().join("crates/lpnn-score/tests/data/sum.onnx"), 1).unwrap();
    let f: Vec<FeatureVector> = (0..5)
        .map(|i| std::array::from_fn(|k| (i * 30 + k) as f32))
        .collect();
    let s = m.score(&f).unwrap();
    for (i, x) in s.iter().enumerate() {
        let want: f32 = (0..30).map(|k| (i * 30 + k) as f32).sum();
        assert_eq!(*x, want);
    }
}

#[test]
fn the_prototypes_model_runs_on_its_raw_convention() {
    let p = root().join("../shared/peers/lpnn/lightprobe_model.onnx");
    let m = Model::from_file(&p, 1).unwrap();
    assert_eq!(m.info.convention, Convention::Prototype);
    let s = m.score(&parity_input()).unwrap();
    assert!(
        s.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)),
        "sigmoid scores"
    );
    assert_eq!(Lpnn::new(m, SelectRule::Top).name(), "lpnn-prototype");
}

#[test]
fn bad_models_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"this is not a protobuf").unwrap();
    let data = root().join("crates/lpnn-score/tests/data");
    let cases: [(PathBuf, &str); 4] = [
        (junk.clone(), "not a loadable ONNX model"),
        (
            data.join("wrong_width.onnx"),
            "expected [1 or dynamic, dynamic N, 30]",
        ),
        (data.join("wrong_layout.onnx"), "lpnn-unity-30 v2"),
        (dir.path().join("missing.onnx"), "cannot read"),
    ];
    for (path, want) in cases {
        let e = match Model::from_file(&path, 1) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("{} loaded", path.display()),
        };
        assert!(e.contains(want), "{}: {e}", path.display());
        assert!(
            e.contains(&path.display().to_string()),
            "names the file: {e}"
        );
    }
    assert!(matches!(
        Model::from_file(&junk, 1),
        Err(ModelError::NotOnnx { .. })
    ));
}
