//! The fuzz targets on the stable toolchain: every file of `fuzz/corpus/<target>` and 20,000
//! seeded mutations of the corpus per target (bit flips, byte overwrites with boundary values,
//! insertions, deletions, truncations, splices) go through the same entry points as
//! `fuzz/fuzz_targets/*.rs`. Each must return (an error or a value), never panic. Seeded: the
//! same inputs every run.

#[path = "../../fuzz/fuzz_targets/eval_probes_check.rs"]
mod eval_probes_check;

use lpnn_bake::scene::import::{ImportOptions, load_slice};
use lpnn_core::layout::Layout;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// Mutated inputs per target (about a second each).
const MUTATIONS: usize = 20_000;

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{} is empty", dir.display());
    files
        .into_iter()
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect()
}

fn mutate(seed: &[u8], other: &[u8], rng: &mut Pcg64Mcg) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = b.len().max(1);
        match rng.random_range(0..6) {
            0 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
            }
            1 if b.len() >= 4 => {
                // A little-endian word set to a boundary value (lengths, counts, offsets).
                let i = rng.random_range(0..b.len() - 3);
                let v: u32 =
                    [0, 1, 0x7fff_ffff, 0xffff_ffff, 0x8000_0000, 4096][rng.random_range(0..6)];
                b[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            2 => {
                let i = rng.random_range(0..=b.len());
                let junk: Vec<u8> = (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
                b.splice(i..i, junk);
            }
            3 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                let n = rng.random_range(1..=(b.len() - i).min(64));
                b.drain(i..i + n);
            }
            4 => b.truncate(rng.random_range(0..len)),
            _ if !other.is_empty() => {
                // Splice a piece of another corpus file in.
                let i = rng.random_range(0..=b.len());
                let j = rng.random_range(0..other.len());
                let n = rng.random_range(1..=(other.len() - j).min(256));
                b.splice(i..i, other[j..j + n].iter().copied());
            }
            _ => {}
        }
    }
    b
}

fn replay(target: &str, run: impl Fn(&[u8])) {
    let files = corpus(target);
    for (p, b) in &files {
        if catch_unwind(AssertUnwindSafe(|| run(b))).is_err() {
            panic!("{target}: {} panics", p.display());
        }
    }
    let mut rng = Pcg64Mcg::seed_from_u64(0x5eed);
    for k in 0..MUTATIONS {
        let (_, seed) = &files[k % files.len()];
        let (_, other) = &files[rng.random_range(0..files.len())];
        let input = mutate(seed, other, &mut rng);
        if catch_unwind(AssertUnwindSafe(|| run(&input))).is_err() {
            let out = std::env::temp_dir().join(format!("lpnn-fuzz-{target}-{k}.bin"));
            std::fs::write(&out, &input).unwrap();
            panic!(
                "{target}: mutation {k} panics; input saved to {}",
                out.display()
            );
        }
    }
}

#[test]
fn import_gltf_corpus_and_mutations() {
    replay("import_gltf", |data| {
        let _ = load_slice(
            data,
            "/nonexistent/fuzz.glb".as_ref(),
            ImportOptions::default(),
        );
    });
}

#[test]
fn read_layout_corpus_and_mutations() {
    replay("read_layout", |data| {
        if let Ok(l) = Layout::read(data) {
            let _ = l.check_tetrahedra();
            let _ = l.sh();
        }
    });
}

#[test]
fn eval_probes_corpus_and_mutations() {
    replay("eval_probes", eval_probes_check::check);
}
