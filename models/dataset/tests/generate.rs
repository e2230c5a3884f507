//! `lpnn-dataset generate`: the same seed gives the same bytes, and the labels are sane.

use std::path::Path;
use std::process::Command;

fn generate(out: &Path) {
    let r = Command::new(env!("CARGO_BIN_EXE_lpnn-dataset"))
        .args([
            "generate",
            "--levels",
            "3",
            "--seed",
            "3",
            "--samples",
            "32",
            "--eps",
            "64",
        ])
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

/// The shape and data of a little-endian f32 `.npy`.
fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    lpnn_bake::io::read_npy_f32(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn same_seed_same_bytes_and_sane_labels() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    generate(a.path());
    generate(b.path());
    let mut names: Vec<_> = std::fs::read_dir(a.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n != "timings.json")
        .collect();
    names.sort();
    assert!(names.len() > 4, "{names:?}");
    for n in &names {
        assert!(
            std::fs::read(a.path().join(n)).unwrap() == std::fs::read(b.path().join(n)).unwrap(),
            "{n:?} differs between two runs"
        );
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.path().join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["feature_layout"]["name"], "lpnn-unity-30");
    let entries = m["level_entries"].as_array().unwrap();
    assert!(!entries.is_empty());
    for e in entries {
        let prefix = a.path().join(e["prefix"].as_str().unwrap());
        let file = |what: &str| {
            npy(&prefix.with_file_name(format!(
                "{}_{what}.npy",
                prefix.file_name().unwrap().to_string_lossy()
            )))
        };
        let (fs, _) = file("features");
        let (_, rank) = file("rank");
        let (ks, keep) = file("keep");
        let n = e["free"].as_u64().unwrap() as usize;
        assert_eq!((fs[0], fs[1], ks[1], rank.len()), (n, 30, 3, n));
        // Ranks are 0, 1/(n-1), ..., 1, each once: one full removal order; rank 1 = removed last.
        let mut sorted: Vec<u32> = rank
            .iter()
            .map(|r| (r * (n - 1) as f32).round() as u32)
            .collect();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..n as u32).collect::<Vec<_>>());
        let counts: Vec<usize> = e["keep_counts"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k.as_u64().unwrap() as usize)
            .collect();
        for i in 0..n {
            let k = &keep[i * 3..i * 3 + 3];
            // Nested: kept at R_t 0.9 implies kept at 0.75 implies kept at 0.5.
            assert!(k[2] <= k[1] && k[1] <= k[0], "candidate {i}: {k:?}");
            for (r, c) in counts.iter().enumerate() {
                // Kept at a level exactly when among its last `c` in the order.
                let last = (rank[i] * (n - 1) as f32).round() as usize >= n - c;
                assert_eq!(k[r] == 1.0, last, "candidate {i} level {r}");
            }
        }
        for (r, c) in counts.iter().enumerate() {
            assert_eq!((0..n).filter(|i| keep[i * 3 + r] == 1.0).count(), *c);
        }
    }
}
