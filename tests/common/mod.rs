//! Helpers shared by the integration tests: the shared data folder and a small seeded RNG.
#![allow(dead_code)]

use std::path::PathBuf;

use glam::{DMat3, DQuat, DVec3};

/// `../shared/data` seen from the repository root.
pub fn shared_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
}

pub fn dtu() -> PathBuf {
    shared_data().join("dtu_scan65")
}

pub fn lego() -> PathBuf {
    shared_data().join("nerf_synthetic_lego")
}

/// SplitMix64: deterministic, seedable, good enough for test inputs.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn vec3(&mut self, lo: f64, hi: f64) -> DVec3 {
        DVec3::new(
            self.uniform(lo, hi),
            self.uniform(lo, hi),
            self.uniform(lo, hi),
        )
    }

    /// A random rotation (normalised random quaternion).
    pub fn rotation(&mut self) -> DMat3 {
        let q = DQuat::from_xyzw(
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
            self.uniform(-1.0, 1.0),
        );
        DMat3::from_quat(q.normalize())
    }
}
