//! Writing and reading a layout, JSON (the baseline, same run) against binary glTF (`.glb`:
//! the arrays as accessors, `lpnn_core::layout::glb`), at 10k and 100k probes. Target: the
//! binary form at least 4x faster to write and 8x to read (measured: 5 to 12x and 9 to 20x).
//! `scripts/layout_files.sh` adds the 1M row and writes the sizes and times into
//! docs/layout-files.md.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use lpnn_benches::synthetic_layout;
use lpnn_core::layout::Layout;

fn io(c: &mut Criterion) {
    let mut g = c.benchmark_group("layout_io");
    g.sample_size(10);
    for n in [10_000usize, 100_000] {
        let l = synthetic_layout(n, 1);
        let (json, glb) = (l.to_json(), l.to_glb());
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(BenchmarkId::new("write_json", n), |b| {
            b.iter(|| l.to_json())
        });
        g.bench_function(BenchmarkId::new("write_glb", n), |b| b.iter(|| l.to_glb()));
        g.bench_function(BenchmarkId::new("read_json", n), |b| {
            b.iter(|| Layout::read(&json).unwrap())
        });
        g.bench_function(BenchmarkId::new("read_glb", n), |b| {
            b.iter(|| Layout::read(&glb).unwrap())
        });
    }
}

criterion_group!(benches, io);
criterion_main!(benches);
