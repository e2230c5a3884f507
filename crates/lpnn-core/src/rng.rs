//! Seeded random streams.
//!
//! Every random choice in lpnn draws from a stream named by `(seed, stage, index)`: the user's
//! seed, a constant per stage (so stages do not share numbers) and the item's index (a candidate,
//! a pixel). Items never share a stream, so results are bit-identical whatever the number of
//! threads or the order in which rayon schedules them.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Stage tags for [`stream`].
pub mod stage {
    pub const CLASSIFY: u64 = 1;
    pub const RADIANCE: u64 = 2;
    pub const FEATURES: u64 = 3;
    pub const PREVIEW: u64 = 4;
    pub const EVAL: u64 = 5;
    pub const PLACEMENT: u64 = 6;
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of item `index` in stage `stage` under the user's `seed`.
pub fn stream(seed: u64, stage: u64, index: u64) -> Pcg64Mcg {
    let a = splitmix64(seed ^ splitmix64(stage));
    let b = splitmix64(a ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
    Pcg64Mcg::seed_from_u64(b)
}

/// PCG's output permutation applied after one step of its 32-bit LCG, used as a hash (Jarzynski
/// and Olano 2020, "Hash functions for GPU rendering"): 32-bit integer arithmetic only.
pub fn pcg_hash(v: u32) -> u32 {
    let s = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let w = ((s >> ((s >> 28) + 4)) ^ s).wrapping_mul(277_803_737);
    (w >> 22) ^ w
}

/// The random stream of one radiance path, the same on both baking backends: 32 bits of
/// counter-based state (WGSL has no 64-bit integers), keyed by the seed, the probe's stream id
/// and the path's number, advanced by PCG's 32-bit LCG and read through its output permutation.
/// `rng_key` and `rand` in the GPU's `common.wgsl` are these functions, and `rand`'s floats are
/// `rand`'s crate's (`next_u32 >> 8` times 2^-24), so a path draws the same numbers on either
/// backend and the two can be compared sample by sample. Path `2i` of a probe is direction i's
/// path, `2i + 1` its emitter sample at the probe.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PathRng {
    state: u32,
}

impl PathRng {
    pub fn new(seed: u64, stream: u64, path: u32) -> PathRng {
        let h = pcg_hash(seed as u32);
        let h = pcg_hash((seed >> 32) as u32 ^ h);
        let h = pcg_hash((stream >> 32) as u32 ^ h);
        let h = pcg_hash(stream as u32 ^ h);
        PathRng {
            state: pcg_hash(path ^ h),
        }
    }
}

impl rand::RngCore for PathRng {
    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
        pcg_hash(old)
    }

    fn next_u64(&mut self) -> u64 {
        rand::rand_core::impls::next_u64_via_u32(self)
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        rand::rand_core::impls::fill_bytes_via_next(self, dst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, RngCore};

    /// The stream's first numbers, as `common.wgsl` computes them (worked by hand from its
    /// `rng_key` and `rand`), and its floats in [0, 1) with 24 bits.
    #[test]
    fn path_rng_is_the_kernels_generator() {
        // seed = (lo 7, hi 3), stream = (lo 9, hi 11), path 5.
        let key = pcg_hash(5 ^ pcg_hash(9 ^ pcg_hash(11 ^ pcg_hash(3 ^ pcg_hash(7)))));
        let mut r = PathRng::new(7 | 3 << 32, 9 | 11 << 32, 5);
        let mut state = key;
        for _ in 0..4 {
            state = state.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
            let s = state;
            let w = ((s >> ((s >> 28) + 4)) ^ s).wrapping_mul(277_803_737);
            let want = ((w >> 22) ^ w) >> 8;
            let x: f32 = r.random();
            assert_eq!(x, want as f32 / 16_777_216.0);
        }
        let mut a = PathRng::new(1, 2, 3);
        let mut b = PathRng::new(1, 2, 4);
        assert_ne!(a.next_u32(), b.next_u32(), "paths are separate streams");
        let mean = (0..100_000).map(|_| a.random::<f32>() as f64).sum::<f64>() / 1e5;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
    }
}
