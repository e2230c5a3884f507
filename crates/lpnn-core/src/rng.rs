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
