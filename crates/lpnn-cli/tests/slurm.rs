//! A tiled bake through a real one-node Slurm (#23): scripts/slurm_tiles_test.sh starts
//! munge, slurmctld and slurmd (stopping them by their pids), runs deploy/slurm's array job
//! with `sbatch --wait` and the merge chained after it, and checks the merged layout against a
//! plain loop over the same tiles, then again after one task is killed mid-bake and requeued.

mod common;

use common::scene;
use std::path::Path;

#[test]
fn a_tiled_bake_through_a_one_node_slurm_equals_a_loop_even_after_a_kill() {
    let work = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm_tiles_test.sh");
    let r = std::process::Command::new("bash")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_lpnn"))
        .arg(scene("cornell_box.glb"))
        .arg(work.path().join("slurm"))
        .output()
        .unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr),
    );
    assert!(r.status.success(), "{out}\n{err}");
    for line in [
        "the array job's merged layout equals the loop's",
        "killed tile 2's lpnn",
        "after the kill and the requeue, the merged layout is the same",
    ] {
        assert!(out.contains(line), "{out}");
    }
}
