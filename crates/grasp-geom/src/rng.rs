//! A tiny, dependency-free, forever-stable random stream, shared by every crate.
//!
//! Splits, augmentation and the detector's anchor/proposal sampling must give the same result
//! for the same seed on every machine and with every version of every dependency, so the
//! project does not rely on `rand`'s algorithms (which may change between releases). It lives
//! in the geometry crate only because that is the one dependency-free crate everything
//! already uses. SplitMix64 (Steele, Lea, Flood 2014) is
//! small, fast and passes BigCrush; it is plenty for shuffles and augmentation parameters.

/// SplitMix64 generator.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// A generator for one cell of a multi-dimensional key, e.g. (seed, epoch, image, copy):
    /// each part is folded in with a full mixing round, so neighbouring keys give unrelated
    /// streams.
    pub fn from_key(parts: &[u64]) -> Self {
        let mut h: u64 = 0x243F_6A88_85A3_08D3; // π's fractional digits, any constant will do.
        for &p in parts {
            h = mix(h ^ mix(p.wrapping_add(0x9E37_79B9_7F4A_7C15)));
        }
        SplitMix64::new(h)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.state)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Uniform integer in `[0, n)` (Lemire's multiply-shift with rejection; unbiased).
    /// `n` must be positive.
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            let low = m as u64;
            if low >= n.wrapping_neg() % n {
                return (m >> 64) as u64;
            }
        }
    }

    /// Uniform integer in `[lo, hi]` (inclusive).
    pub fn int_inclusive(&mut self, lo: i64, hi: i64) -> i64 {
        lo + self.below((hi - lo + 1) as u64) as i64
    }

    /// Fisher–Yates shuffle (stable algorithm: this exact sequence is part of the split
    /// definition).
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i as u64 + 1) as usize;
            items.swap(i, j);
        }
    }
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_reference_splitmix64_stream() {
        // First outputs of SplitMix64 seeded with 0, as printed by the reference C code
        // (Vigna, prng.di.unimi.it/splitmix64.c).
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn ranges_and_shuffle() {
        let mut r = SplitMix64::new(7);
        let mut counts = [0usize; 5];
        for _ in 0..5000 {
            let v = r.int_inclusive(-2, 2);
            counts[(v + 2) as usize] += 1;
            let f = r.uniform(3.0, 4.0);
            assert!((3.0..4.0).contains(&f));
        }
        // Each of 5 values expected 1000 times; ±15% is > 6 sigma.
        assert!(
            counts.iter().all(|&c| (850..1150).contains(&c)),
            "{counts:?}"
        );
        let mut v: Vec<u32> = (0..50).collect();
        r.shuffle(&mut v);
        let mut sorted = v.clone();
        sorted.sort();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
        assert_ne!(v, sorted);
    }

    #[test]
    fn keys_give_distinct_streams() {
        let a = SplitMix64::from_key(&[1, 0, 100, 0]).next_u64();
        let b = SplitMix64::from_key(&[1, 0, 100, 1]).next_u64();
        let c = SplitMix64::from_key(&[1, 0, 101, 0]).next_u64();
        assert!(a != b && a != c && b != c);
        assert_eq!(a, SplitMix64::from_key(&[1, 0, 100, 0]).next_u64());
    }
}
