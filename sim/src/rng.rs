//! Seeded random streams: every draw of the harness comes from a ChaCha8 generator seeded with
//! a run's or dataset's seed on a stream numbered for its purpose, so that draws of one purpose
//! never depend on how many another made.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The ChaCha8 generator of `seed` on stream `id`.
pub fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}
