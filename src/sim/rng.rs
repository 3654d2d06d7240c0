//! A small deterministic PRNG (SplitMix64) with uniform and Gaussian draws,
//! and [`stream`] to derive independent streams from (seed, purpose, index)
//! so that parallel work gives the same numbers in any schedule. Not for
//! cryptography; no dependency.

/// SplitMix64 (Steele, Lea, Flood 2014): 64-bit state, passes BigCrush.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The stream for `(seed, purpose, index)`, e.g. (seed, DEPTH, frame * rows + row).
pub fn stream(seed: u64, purpose: u64, index: u64) -> Rng {
    Rng::new(mix(mix(seed ^ 0x5151_5151_5151_5151).wrapping_add(purpose)).wrapping_add(mix(index)))
}

/// A stateless hash of two integers to [0, 1) (procedural textures).
pub fn hash01(a: u64, b: u64) -> f64 {
    (mix(mix(a).wrapping_add(b).wrapping_add(0x9e37_79b9_7f4a_7c15)) >> 11) as f64
        * (1.0 / (1u64 << 53) as f64)
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.state)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box-Muller, one of the pair).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}
