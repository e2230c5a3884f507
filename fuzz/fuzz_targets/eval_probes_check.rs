//! The body of the `eval_probes` fuzz target, shared with its stable replay
//! (`tests/tests/fuzz_replay.rs`): any bytes as the file `lpnn eval` reads give an error, or
//! probes whose interpolation at fixed evaluation points has finite figures; never a panic.

use glam::DVec3;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::io::parse_probes;
use lpnn_bake::job::eval_points::{EvalPoints, evaluate};
use lpnn_bake::scene::Scene;
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::sh::Sh9Rgb;

pub fn check(data: &[u8]) {
    let bounds = (DVec3::splat(-10.0), DVec3::splat(10.0));
    let Ok(p) = parse_probes("fuzz.json".as_ref(), data, bounds) else {
        return;
    };
    let mut sh = Sh9Rgb::ZERO;
    sh.coeffs[0] = [1.0; 3];
    let eps = EvalPoints {
        positions: (0..8).map(|i| DVec3::splat(i as f64 - 4.0)).collect(),
        reference: vec![sh; 8],
        rebake: vec![sh; 8],
        more: Vec::new(),
        place_s: 0.0,
    };
    // No geometry: nothing hides a probe.
    let scene = Scene::default();
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    // The probes' own SH, then each lighting scenario's a layout holds.
    let lightings = std::iter::once(&p.sh).chain(p.scenarios.iter().map(|(_, _, sh)| sh));
    for sh in lightings {
        assert_eq!(sh.len(), p.positions.len());
        if let Ok(r) = evaluate(&tracer, &p.positions, sh, &eps, 0) {
            assert_eq!(r.leaks.map(|l| l.mean_share), Some(0.0));
            assert!(r.layout.display_percent.is_finite());
            assert!(r.layout.relative_rmse.is_finite());
            assert!(r.layout.vvp21_percent.is_finite());
        }
    }
}
