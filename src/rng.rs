//! SplitMix64 (Steele, Lea, Flood 2014): a small, seeded, platform-independent generator — the
//! same numbers on every machine and build, which random push trains and sweep cases need to be
//! reproducible from their seeds alone. And FNV-1a, for fingerprints of files.

/// The generator's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, (a, b): (f64, f64)) -> f64 {
        a + (b - a) * self.next_f64()
    }
}

/// FNV-1a, 64 bits.
#[derive(Clone, Copy, Debug)]
#[cfg(feature = "sweep")]
pub struct Fnv(u64);

#[cfg(feature = "sweep")]
impl Fnv {
    pub fn new() -> Self {
        Self(0xcbf29ce484222325)
    }
    pub fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= *b as u64;
            self.0 = self.0.wrapping_mul(0x100000001b3);
        }
    }
    pub fn finish(&self) -> u64 {
        self.0
    }
}

#[cfg(feature = "sweep")]
impl Default for Fnv {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    /// The reference sequence of SplitMix64 for seed 1234567 (Vigna's `splitmix64.c`).
    #[test]
    fn splitmix_matches_the_reference() {
        let mut r = SplitMix64(1234567);
        assert_eq!(r.next_u64(), 6457827717110365317);
        assert_eq!(r.next_u64(), 3203168211198807973);
    }
    #[test]
    #[cfg(feature = "sweep")]
    fn fnv_of_a_known_string() {
        let mut h = Fnv::new();
        h.write(b"a");
        assert_eq!(h.finish(), 0xaf63dc4c8601ec8c);
    }
}
