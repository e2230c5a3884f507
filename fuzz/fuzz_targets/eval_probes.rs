//! Any bytes as the file given to `lpnn eval` (a layout or a candidates file): an error, or
//! probes whose interpolation at fixed evaluation points gives finite figures; never a panic.
#![no_main]

use glam::DVec3;
use libfuzzer_sys::fuzz_target;
use lpnn_bake::eval_points::{EvalPoints, evaluate};
use lpnn_bake::output::parse_probes;
use lpnn_core::sh::Sh9Rgb;

fuzz_target!(|data: &[u8]| {
    let bounds = (DVec3::splat(-10.0), DVec3::splat(10.0));
    if let Ok(p) = parse_probes("fuzz.json".as_ref(), data, bounds) {
        let mut sh = Sh9Rgb::ZERO;
        sh.coeffs[0] = [1.0; 3];
        let eps = EvalPoints {
            positions: (0..8).map(|i| DVec3::splat(i as f64 - 4.0)).collect(),
            reference: vec![sh; 8],
            rebake: vec![sh; 8],
        };
        if let Ok(r) = evaluate(&p.positions, &p.sh, &eps, 0) {
            assert!(r.layout.display_percent.is_finite());
            assert!(r.layout.relative_rmse.is_finite());
            assert!(r.layout.vvp21_percent.is_finite());
        }
    }
});
