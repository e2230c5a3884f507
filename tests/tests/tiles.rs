//! A tile's bake is the single bake's where it matters (#23): the candidates of a window of
//! the lattice classify and bake to the same SH, bit for bit, and those of a tile's core (a
//! default halo from the window's border) get the same features.

mod common;

use common::shared_scene;
use glam::UVec3;
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::scene::import;
use lpnn_bake::tiles::plan::{default_halo, split};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::progress::Progress;

#[test]
fn a_window_bakes_as_the_whole_lattice_does() {
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let mut chain = ChainSettings {
        density: Density::Resolution(14),
        ..ChainSettings::default()
    }
    .with_seed(3);
    chain.radiance.samples = 16;
    let q = Progress::quiet();
    let whole = bake_candidates(&tracer, &CpuBackend, &chain, &q).unwrap();
    let f = &chain.features;
    let halo = default_halo(
        whole.lattice.spacing,
        f.variance_radius.max(f.normal_radius),
    );
    let tiles = split(whole.lattice.dims, [2, 2, 1], halo);
    let (mut same_features, mut deep) = (0, 0);
    for t in &tiles {
        chain.window = Some(t.halo);
        let part = bake_candidates(&tracer, &CpuBackend, &chain, &q).unwrap();
        assert_eq!(part.whole, whole.lattice);
        assert_eq!(part.lattice.len(), t.halo.len());
        for i in 0..part.lattice.len() {
            let g = part.whole_index(i);
            let c = whole.lattice.coords(g);
            assert!(t.halo.contains(c));
            assert_eq!(part.world_position(i), whole.world_position(g));
            assert_eq!(part.classes[i], whole.classes[g], "candidate {g}");
            assert_eq!(part.sh[i], whole.sh[g], "candidate {g}: SH");
            // Reads of the SH field stay inside the window deeper than the features' reach.
            if t.core.contains(c) && t.halo.depth(c, whole.lattice.dims) >= halo - 1 {
                deep += 1;
                same_features += (part.features[i] == whole.features[g]) as usize;
            }
        }
    }
    assert!(deep > 100, "{deep} candidates deep inside the halos");
    assert_eq!(same_features, deep, "features deep inside the halo");
    // A window past the lattice is refused.
    chain.window = Some(lpnn_core::candidates::CellBox {
        lo: [0; 3],
        hi: (whole.lattice.dims + UVec3::X).to_array(),
    });
    let e = bake_candidates(&tracer, &CpuBackend, &chain, &q).unwrap_err();
    assert!(e.to_string().contains("reaches past"), "{e}");
}
