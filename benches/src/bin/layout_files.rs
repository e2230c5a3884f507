//! Sizes and read/write times of a layout as JSON (the baseline, same run) and as binary glTF,
//! at 10k, 100k and 1M probes: a markdown table on stdout (`scripts/layout_files.sh` writes it
//! into docs/layout-files.md). Each time is the median of `--rounds` (default 3), through a
//! file in a temporary folder: bytes made and written, or read and parsed and checked as
//! `lpnn eval` reads them (without the Delaunay check, which is the same for both).
//!
//!   layout_files [--rounds R] [--sizes 10000,100000,1000000]

use lpnn_benches::synthetic_layout;
use lpnn_core::layout::Layout;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let rounds: usize = arg("--rounds").map_or(3, |r| r.parse().expect("--rounds N"));
    let sizes: Vec<usize> = arg("--sizes").map_or(vec![10_000, 100_000, 1_000_000], |s| {
        s.split(',')
            .map(|n| n.parse().expect("--sizes N,N"))
            .collect()
    });
    let dir = tempfile::tempdir().expect("a temporary folder");
    println!(
        "| probes | tetrahedra | JSON MB | GLB MB | size, GLB / JSON | write JSON s | write GLB s | write, JSON / GLB | read JSON s | read GLB s | read, JSON / GLB |"
    );
    println!("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for n in sizes {
        let layout = synthetic_layout(n, 1);
        let mut row = Vec::new();
        for (name, encode) in [
            ("json", Layout::to_json as fn(&Layout) -> Vec<u8>),
            ("glb", Layout::to_glb),
        ] {
            let path = dir.path().join(format!("layout.{name}"));
            let write = median(
                (0..rounds)
                    .map(|_| {
                        let t = Instant::now();
                        lpnn_bake::io::write_atomic(&path, &encode(&layout)).expect("written");
                        t.elapsed().as_secs_f64()
                    })
                    .collect(),
            );
            let read = median(
                (0..rounds)
                    .map(|_| {
                        let t = Instant::now();
                        let back =
                            Layout::read(&std::fs::read(&path).expect("read")).expect("a layout");
                        assert_eq!(back.probes.len(), n);
                        t.elapsed().as_secs_f64()
                    })
                    .collect(),
            );
            let size = std::fs::metadata(&path).expect("written").len() as f64 / 1e6;
            row.push((size, write, read));
        }
        let ((js, jw, jr), (gs, gw, gr)) = (row[0], row[1]);
        assert!(Layout::read(&layout.to_glb()).expect("reads back") == layout);
        println!(
            "| {n} | {} | {js:.1} | {gs:.1} | {:.2} | {jw:.3} | {gw:.3} | {:.1}x | {jr:.3} | {gr:.3} | {:.1}x |",
            layout.tetrahedra.len(),
            gs / js,
            jw / gw,
            jr / gr
        );
    }
}
