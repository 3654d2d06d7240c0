//! The one small deterministic PRNG of the library: SplitMix64 (Steele,
//! Lea, Flood 2014) with uniform, Gaussian, unit-vector and joint draws, plus
//! [`stream`] to derive independent streams from (seed, purpose, index) so
//! that parallel work gives the same numbers in any schedule, and
//! [`hash01`] for stateless procedural noise.
//!
//! Owns: random numbers for IK restarts, reach sampling, model sampling,
//! simulation and tests. Does not own: anything cryptographic; no dependency.

use nalgebra::Vector3;

/// SplitMix64: 64-bit state, passes BigCrush.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The stream for `(seed, purpose, index)`, e.g. (seed, DEPTH, frame * rows + row).
pub fn stream(seed: u64, purpose: u64, index: u64) -> SplitMix64 {
    SplitMix64::new(
        mix(mix(seed ^ 0x5151_5151_5151_5151).wrapping_add(purpose)).wrapping_add(mix(index)),
    )
}

/// A stateless hash of two integers to [0, 1) (procedural textures).
pub fn hash01(a: u64, b: u64) -> f64 {
    (mix(mix(a).wrapping_add(b).wrapping_add(0x9e37_79b9_7f4a_7c15)) >> 11) as f64
        * (1.0 / (1u64 << 53) as f64)
}

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.0)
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

    /// A uniformly random unit vector.
    pub fn unit_vector(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(self.normal(), self.normal(), self.normal());
            if let Some(u) = v.try_normalize(1e-9) {
                return u;
            }
        }
    }

    /// Uniform joint values within `limits`.
    pub fn joints(&mut self, limits: &[(f64, f64)]) -> Vec<f64> {
        limits
            .iter()
            .map(|&(lo, hi)| lo + (hi - lo) * self.uniform())
            .collect()
    }
}
