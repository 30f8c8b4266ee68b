//! A small deterministic generator for the unit tests' random matrices.

/// Xorshift64 from `seed` (nonzero): each call gives the next number,
/// uniform in `[−0.5, 0.5)` (53 bits).
pub(crate) fn centred_uniform(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}
