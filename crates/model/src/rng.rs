//! The project's two small seeded generators, so that every seeded result (intention
//! points, weight initialisation, data order, bench inputs) is reproducible bit for bit
//! on any machine without a random-number crate.

/// Marsaglia's xorshift64 (shifts 13, 7, 17): intention-point seeding and the epochs' order.
#[derive(Debug, Clone)]
pub struct XorShift64(pub u64);

impl XorShift64 {
    /// The next 64 random bits (the state must not be 0).
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in [0, 1), from the top 53 bits.
    pub fn uniform_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Vigna's xorshift64* (shifts 12, 25, 27, then a multiply): weight initialisation and
/// bench inputs.
#[derive(Debug, Clone)]
pub struct XorShift64Star(pub u64);

impl XorShift64Star {
    /// Uniform in [0, 1), from the top 24 bits of the scrambled output (the state must not be 0).
    pub fn uniform_f32(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.uniform_f32()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generators_give_their_published_sequences() {
        // xorshift64 from 1: 1 ^ 1 << 13 = 8193; ^ >> 7 = 8193 ^ 64 = 8257;
        // ^ << 17 = 8257 ^ 1082261504 = 1082269761 (worked by hand from the three shifts).
        assert_eq!(XorShift64(1).next_u64(), 1_082_269_761);
        // xorshift64* from 1: 1 ^ 0 = 1; ^ 1 << 25 = 33554433; ^ >> 27 = 33554433 (the
        // shift leaves nothing); the multiply's top 24 bits / 2^24, computed with Python's
        // integers: (33554433 * 0x2545F4914F6CDD1D) % 2**64 >> 40 = 4711630.
        let mut star = XorShift64Star(1);
        assert_eq!(star.uniform_f32() * (1u64 << 24) as f32, 4711630.0);
        for _ in 0..1000 {
            let u = star.uniform_f32();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
