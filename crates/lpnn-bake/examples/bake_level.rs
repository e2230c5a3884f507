//! `cargo run -p lpnn-bake --example bake_level [SCENE.glb] [OUT.json]`: bakes a level as
//! `lpnn bake` does (its defaults), writes the layout, and looks lighting up at the level's
//! centre through the stored tetrahedra. Without arguments it bakes the shared PCCMExample
//! scene, found from the crate's folder, so it runs from any working folder.

use lpnn_bake::Bake;
use lpnn_bake::lpnn_core::progress::Observer;
use lpnn_bake::lpnn_core::sampler::{Hint, Sampler};
use std::path::PathBuf;

/// Prints each stage as it starts, and warnings.
struct Stages;

impl Observer for Stages {
    fn start(&self, stage: &str, total: Option<u64>) {
        match total {
            Some(n) => eprintln!("{stage}: {n} steps"),
            None => eprintln!("{stage}"),
        }
    }
    fn warning(&self, text: &str) {
        eprintln!("warning: {text}");
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args_os().skip(1);
    let scene = args.next().map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes/PCCMExample.glb")
    });
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("lpnn-example-layout.json"));
    let run = Bake::new(&scene)
        .resolution(8)
        .samples(64)
        .observer(&Stages)
        .run()?;
    let layout = &run.output.layout;
    std::fs::write(&out, layout.to_json())?;
    println!("{run}");
    println!("wrote {}", out.display());
    let (lo, hi) = layout.probes.iter().fold(
        (lpnn_bake::glam::DVec3::MAX, lpnn_bake::glam::DVec3::MIN),
        |(lo, hi), p| {
            let q = lpnn_bake::glam::DVec3::from(p.position);
            (lo.min(q), hi.max(q))
        },
    );
    let centre = (lo + hi) * 0.5;
    let sampler = Sampler::new(layout)?;
    let irradiance = sampler.irradiance_at(centre, lpnn_bake::glam::Vec3::Y, &mut Hint::default());
    println!("irradiance facing up at {centre:.2}: {irradiance:.4}");
    Ok(())
}
