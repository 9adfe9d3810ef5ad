//! Bit-level writer and reader for the binary formats ([`super::record`],
//! [`super::snapshot`]), with the integer codes both use.
//!
//! The values a record holds are mostly small integers and residuals of predictions, whose
//! size varies from field to field and along a field: adaptive Rice codes (the parameter
//! follows a running mean of the field's recent values, as in LOCO-I) spend close to the
//! entropy of such values without a table in the file. The reader never panics: every read
//! is bounds-checked and answers [`BitError`] past the end of the data.

/// Past the end of the data, or a value that cannot be what was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BitError {
    /// The data ends before the value does.
    #[error("truncated: the data ends inside a value")]
    Truncated,
    /// A decoded value is out of its range.
    #[error("invalid {0}")]
    Invalid(&'static str),
}

/// Bits, most significant first, into bytes.
#[derive(Debug, Default)]
pub struct BitWriter {
    out: Vec<u8>,
    /// The pending bits (fewer than 32) in the low end: flushed 32 at a time, since a
    /// session record is millions of short codes.
    acc: u64,
    pending: u32,
}

impl BitWriter {
    /// An empty writer.
    pub fn new() -> BitWriter {
        BitWriter::default()
    }

    /// The low `bits` bits of `v` (`bits` <= 64).
    pub fn put(&mut self, v: u64, bits: u32) {
        if bits > 32 {
            self.put(v >> 32, bits - 32);
            self.put(v & 0xffff_ffff, 32);
            return;
        }
        if bits == 0 {
            return;
        }
        let v = v & ((1u64 << bits) - 1);
        // Fewer than 32 pending and at most 32 more: they fit the 64-bit accumulator.
        self.acc = (self.acc << bits) | v;
        self.pending += bits;
        if self.pending >= 32 {
            self.pending -= 32;
            let word = (self.acc >> self.pending) as u32;
            self.out.extend_from_slice(&word.to_be_bytes());
        }
        self.acc &= (1u64 << self.pending) - 1;
    }

    /// `n` one bits then a zero, or `limit` ones and no zero when `n` >= `limit`.
    fn unary(&mut self, n: u32, limit: u32) {
        let mut left = n.min(limit);
        while left >= 32 {
            self.put(0xffff_ffff, 32);
            left -= 32;
        }
        self.put((1u64 << left) - 1, left);
        if n < limit {
            self.put(0, 1);
        }
    }

    /// Elias-gamma-like code of any u64: its bit length in unary, then the bits below the
    /// top one (2 log2 v + 1 bits; 1 bit for 0).
    pub fn gamma(&mut self, v: u64) {
        let len = 64 - v.leading_zeros();
        self.unary(len, 64);
        if len > 1 {
            self.put(v, len - 1);
        }
    }

    /// `v` with the adaptive Rice code of `ctx`.
    pub fn rice(&mut self, ctx: &mut Adaptive, v: u64) {
        let k = ctx.k();
        let q = v >> k;
        if q < RICE_ESCAPE as u64 {
            self.unary(q as u32, RICE_ESCAPE);
            self.put(v, k);
        } else {
            self.unary(RICE_ESCAPE, RICE_ESCAPE);
            self.put(v, 64);
        }
        ctx.update(v);
    }

    /// A signed value, zigzag-mapped, with the adaptive Rice code of `ctx`.
    pub fn rice_signed(&mut self, ctx: &mut Adaptive, v: i64) {
        self.rice(ctx, zigzag(v));
    }

    /// The bytes, the last one padded with zero bits.
    pub fn finish(mut self) -> Vec<u8> {
        while self.pending >= 8 {
            self.pending -= 8;
            self.out.push((self.acc >> self.pending) as u8);
        }
        if self.pending > 0 {
            self.out.push((self.acc << (8 - self.pending)) as u8);
        }
        self.out
    }
}

/// A quotient this large is written as the escape and the value in 64 raw bits, so a
/// value far above the running mean costs at most 88 bits.
const RICE_ESCAPE: u32 = 24;

/// The state of one adaptive Rice code: the sum and count of recent values (halved every
/// 32 values so the parameter follows the field as it changes).
#[derive(Debug, Clone, Copy)]
pub struct Adaptive {
    sum: u64,
    count: u64,
}

impl Default for Adaptive {
    fn default() -> Adaptive {
        Adaptive { sum: 4, count: 1 }
    }
}

impl Adaptive {
    /// The Rice parameter: the least k with count * 2^k >= sum.
    fn k(&self) -> u32 {
        let q = self.sum.div_ceil(self.count);
        (64 - q.saturating_sub(1).leading_zeros()).min(62)
    }

    fn update(&mut self, v: u64) {
        // An outlier counts as at most 16 times the mean: unclamped, one 40-bit residual
        // would hold k near 40 for the hundreds of values the halving takes to forget it.
        let cap = (self.sum / self.count + 1).saturating_mul(16);
        self.sum = self.sum.saturating_add(v.min(cap));
        self.count += 1;
        if self.count >= 32 {
            self.sum /= 2;
            self.count /= 2;
        }
    }
}

/// Signed to unsigned, small magnitudes to small values: 0, -1, 1, -2...
pub fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

/// The inverse of [`zigzag`].
pub fn unzigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
}

/// Reads what a [`BitWriter`] wrote.
#[derive(Debug)]
pub struct BitReader<'a> {
    data: &'a [u8],
    /// The next bit.
    pos: usize,
}

impl<'a> BitReader<'a> {
    /// A reader at the start of `data`.
    pub fn new(data: &'a [u8]) -> BitReader<'a> {
        BitReader { data, pos: 0 }
    }

    /// Bits left.
    pub fn remaining(&self) -> usize {
        self.data.len() * 8 - self.pos
    }

    /// `bits` bits (<= 64).
    pub fn get(&mut self, bits: u32) -> Result<u64, BitError> {
        if bits > 32 {
            let hi = self.get(bits - 32)?;
            let lo = self.get(32)?;
            return Ok((hi << 32) | lo);
        }
        if bits == 0 {
            return Ok(0);
        }
        if self.remaining() < bits as usize {
            return Err(BitError::Truncated);
        }
        let byte = self.pos / 8;
        let mut window = [0u8; 8];
        let avail = (self.data.len() - byte).min(8);
        window[..avail].copy_from_slice(&self.data[byte..byte + avail]);
        let word = u64::from_be_bytes(window) << (self.pos % 8);
        self.pos += bits as usize;
        Ok(word >> (64 - bits))
    }

    /// Counts one bits up to a zero (consumed) or up to `limit` ones.
    fn unary(&mut self, limit: u32) -> Result<u32, BitError> {
        let mut n = 0;
        while n < limit {
            // Up to 32 bits at a time: the ones before the first zero.
            let take = (limit - n).min(32).min(self.remaining() as u32);
            if take == 0 {
                return Err(BitError::Truncated);
            }
            let start = self.pos;
            let chunk = self.get(take)? << (64 - take);
            let ones = chunk.leading_ones().min(take);
            n += ones;
            if ones < take {
                // Rewind to just after the terminating zero.
                self.pos = start + ones as usize + 1;
                return Ok(n);
            }
        }
        Ok(n)
    }

    /// See [`BitWriter::gamma`].
    pub fn gamma(&mut self) -> Result<u64, BitError> {
        let len = self.unary(64)?;
        Ok(match len {
            0 => 0,
            1 => 1,
            len => (1u64 << (len - 1)) | self.get(len - 1)?,
        })
    }

    /// See [`BitWriter::rice`].
    pub fn rice(&mut self, ctx: &mut Adaptive) -> Result<u64, BitError> {
        let k = ctx.k();
        let q = self.unary(RICE_ESCAPE)?;
        let v = if q < RICE_ESCAPE {
            ((q as u64) << k) | self.get(k)?
        } else {
            self.get(64)?
        };
        ctx.update(v);
        Ok(v)
    }

    /// See [`BitWriter::rice_signed`].
    pub fn rice_signed(&mut self, ctx: &mut Adaptive) -> Result<i64, BitError> {
        self.rice(ctx).map(unzigzag)
    }

    /// A count of items each taking at least one bit: refused when more than the bits
    /// left, so that damaged data never makes a huge allocation.
    pub fn count(&mut self, what: &'static str) -> Result<usize, BitError> {
        let n = self.gamma()?;
        if n > self.remaining() as u64 {
            return Err(BitError::Invalid(what));
        }
        Ok(n as usize)
    }

    /// Only the zero padding of the last byte is left.
    pub fn at_end(&self) -> bool {
        self.remaining() < 8
            && self
                .data
                .last()
                .is_none_or(|b| self.pos.is_multiple_of(8) || b & (0xff >> (self.pos % 8)) == 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The writer against the plain byte-at-a-time packing it replaced, on random widths
    /// and values: the same bytes, to the padding of the last.
    #[test]
    fn words_are_flushed_as_the_bytes_one_at_a_time_would_be() {
        fn reference(puts: &[(u64, u32)]) -> Vec<u8> {
            let mut bits: Vec<bool> = Vec::new();
            for &(v, n) in puts {
                bits.extend((0..n).rev().map(|i| (v >> i) & 1 == 1));
            }
            bits.chunks(8)
                .map(|c| {
                    c.iter()
                        .enumerate()
                        .fold(0u8, |b, (i, &x)| b | ((x as u8) << (7 - i)))
                })
                .collect()
        }
        let mut rng = crate::rng::Rng::new(0x2545_F491_4F6C_DD1D);
        for round in 0..500 {
            let count = (rng.uniform() * 60.0) as usize;
            let puts: Vec<(u64, u32)> = (0..count)
                .map(|_| {
                    let n = (rng.uniform() * 65.0) as u32;
                    let v = (rng.uniform() * u64::MAX as f64) as u64;
                    (v, n.min(64))
                })
                .collect();
            let mut w = BitWriter::new();
            for &(v, n) in &puts {
                w.put(v, n);
            }
            assert_eq!(w.finish(), reference(&puts), "round {round}: {puts:?}");
        }
    }

    #[test]
    fn every_code_reads_back() {
        let values = [0u64, 1, 2, 3, 7, 8, 255, 1 << 20, u64::MAX - 1, u64::MAX];
        let mut w = BitWriter::new();
        let mut ctx = Adaptive::default();
        for &v in &values {
            w.gamma(v);
            w.rice(&mut ctx, v);
            w.put(v, 13);
            w.rice_signed(&mut ctx, v as i64);
        }
        let bytes = w.finish();
        let mut r = BitReader::new(&bytes);
        let mut ctx = Adaptive::default();
        for &v in &values {
            assert_eq!(r.gamma().unwrap(), v);
            assert_eq!(r.rice(&mut ctx).unwrap(), v);
            assert_eq!(r.get(13).unwrap(), v & 0x1fff);
            assert_eq!(r.rice_signed(&mut ctx).unwrap(), v as i64);
        }
        assert!(r.at_end());
        assert_eq!(r.get(9), Err(BitError::Truncated));
        for v in [0i64, -1, 1, i64::MIN, i64::MAX] {
            assert_eq!(unzigzag(zigzag(v)), v);
        }
    }
}
