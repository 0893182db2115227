//! [`EnvRng`]: the per-environment random generator, a ChaCha8 stream bit for bit identical to
//! `rand_chacha::ChaCha8Rng` but buffering one 64-byte block instead of four (112 bytes in all
//! instead of 304), so that many environments fit in less memory (issue 14: <= 1 KiB of state per
//! environment).
//!
//! # The ChaCha block function
//!
//! The state is 16 little-endian `u32` words in rand_chacha's layout (RFC 7539 §2.3, except that
//! words 12-13 hold a 64-bit block counter and words 14-15 a 64-bit stream id, as in Bernstein's
//! original ChaCha, instead of RFC 7539's 32-bit counter and 96-bit nonce):
//!
//! ```text
//! x0  = 0x61707865  x1  = 0x3320646e  x2  = 0x79622d32  x3  = 0x6b206574   ("expand 32-byte k")
//! x4  = key[0]      x5  = key[1]      x6  = key[2]      x7  = key[3]
//! x8  = key[4]      x9  = key[5]      x10 = key[6]      x11 = key[7]
//! x12 = counter_lo  x13 = counter_hi  x14 = stream_lo   x15 = stream_hi
//! ```
//!
//! The quarter round QR(a, b, c, d) (all sums mod 2³², `<<<` a left rotation):
//!
//! ```text
//! a += b; d ^= a; d <<<= 16;
//! c += d; b ^= c; b <<<= 12;
//! a += b; d ^= a; d <<<= 8;
//! c += d; b ^= c; b <<<= 7;
//! ```
//!
//! A double round is a column round QR(0,4,8,12) QR(1,5,9,13) QR(2,6,10,14) QR(3,7,11,15) then a
//! diagonal round QR(0,5,10,15) QR(1,6,11,12) QR(2,7,8,13) QR(3,4,9,14). ChaCha8 runs 4 double
//! rounds (ChaCha20: 10), and the output block is the final state plus the input state, word by
//! word (mod 2³²). Block `n` of the stream has counter `n` (wrapping at 2⁶⁴); the generator hands
//! out its 16 words in order, so word `w` of the stream is word `w mod 16` of block `w / 16`.
//!
//! # The stream of `next_u32`, `next_u64` and `fill_bytes`
//!
//! As rand_core's `BlockRng` (which `ChaCha8Rng` uses) does: `next_u32` returns the next word;
//! `next_u64` the next two words, low word first, across a block boundary too (no word is skipped
//! when only one is left in the block); `fill_bytes` writes the next words little-endian and uses
//! only the first bytes of the last word when the length is not a multiple of 4 (the rest of that
//! word is discarded); an empty `fill_bytes` consumes nothing. `seed_from_u64` is rand_core's
//! default (PCG32 expansion into the 32-byte seed), `from_seed` reads the key little-endian, with
//! counter and stream 0.

use std::fmt;

use multiversion::multiversion;
use rand::rand_core::{Infallible, SeedableRng, TryRng};
use wide::u32x4;

/// Words of one ChaCha block.
const BLOCK_WORDS: usize = 16;

/// "expand 32-byte k", the first row of every ChaCha state (RFC 7539 §2.3).
const CONSTANTS: [u32; 4] = [0x6170_7865, 0x3320_646e, 0x7962_2d32, 0x6b20_6574];

/// Double rounds of ChaCha8 (8 rounds).
const CHACHA8_DOUBLE_ROUNDS: u32 = 4;

/// One row of the 4×4 ChaCha state (see the module docs), one SIMD register (SSE2 on x86-64):
/// `+` is the lane-wise sum mod 2³², `^` the lane-wise xor.
type Row = u32x4;

/// Lane-wise (a ^ b) <<< r.
#[inline(always)]
fn xor_rotl(a: Row, b: Row, r: u32) -> Row {
    let x = a ^ b;
    (x << r) | (x >> (32 - r))
}

/// The quarter round (module docs) on the four columns of rows a, b, c, d at once: lane i is
/// QR(a[i], b[i], c[i], d[i]).
#[inline(always)]
fn quarter_rounds(a: &mut Row, b: &mut Row, c: &mut Row, d: &mut Row) {
    *a += *b;
    *d = xor_rotl(*d, *a, 16);
    *c += *d;
    *b = xor_rotl(*b, *c, 12);
    *a += *b;
    *d = xor_rotl(*d, *a, 8);
    *c += *d;
    *b = xor_rotl(*b, *c, 7);
}

/// One ChaCha block of `2 · double_rounds` rounds: the key stream for `key` (8 little-endian
/// words), block `counter` and stream `stream`, written to `out` (layout and equations in the
/// module docs).
///
/// The state is kept as four rows, so that the four quarter rounds of a column round are one
/// lane-wise operation on rows; the diagonal round is the same operation after rotating row 1 left
/// by one lane, row 2 by two and row 3 by three, which moves diagonal i into column i
/// (QR(0,5,10,15) into column 0, QR(1,6,11,12) into column 1, …), and the rotations back.
/// One block is a chain of dependent operations (about 130 cycles with SSE2 alone, see
/// [`chacha8_block`] for the faster builds); rand_chacha computes
/// four at once in wider registers, about twice the throughput per block, for four times the
/// buffer.
#[inline(always)]
fn chacha_block(key: &[u32; 8], counter: u64, stream: u64, double_rounds: u32, out: &mut [u32; BLOCK_WORDS]) {
    let input: [Row; 4] = [
        Row::from_array(CONSTANTS),
        Row::from_array([key[0], key[1], key[2], key[3]]),
        Row::from_array([key[4], key[5], key[6], key[7]]),
        Row::from_array([counter as u32, (counter >> 32) as u32, stream as u32, (stream >> 32) as u32]),
    ];
    let [mut a, mut b, mut c, mut d] = input;
    for _ in 0..double_rounds {
        quarter_rounds(&mut a, &mut b, &mut c, &mut d);
        (b, c, d) = (
            b.shuffle_consts::<1, 2, 3, 0>(),
            c.shuffle_consts::<2, 3, 0, 1>(),
            d.shuffle_consts::<3, 0, 1, 2>(),
        );
        quarter_rounds(&mut a, &mut b, &mut c, &mut d);
        (b, c, d) = (
            b.shuffle_consts::<3, 0, 1, 2>(),
            c.shuffle_consts::<2, 3, 0, 1>(),
            d.shuffle_consts::<1, 2, 3, 0>(),
        );
    }
    for (r, (row, start)) in [a, b, c, d].into_iter().zip(input).enumerate() {
        out[4 * r..4 * r + 4].copy_from_slice(&(row + start).to_array());
    }
}

/// The ChaCha8 block `counter` of stream 0 for `key`, into `out`. Compiled also for AVX-512VL
/// and AVX2 and picked at run time (`multiversion`, as the batch kernel), because the baseline
/// x86-64 build has no vector rotation: with AVX-512VL a block takes about 40 % less time
/// (drawing u64s: 2.7 instead of 4.5 ns each on the development machine).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2", "x86_64+avx2"))]
fn chacha8_block(key: &[u32; 8], counter: u64, out: &mut [u32; BLOCK_WORDS]) {
    chacha_block(key, counter, 0, CHACHA8_DOUBLE_ROUNDS, out);
}

/// The random generator of one environment: ChaCha8 with a 64-bit block counter and stream 0,
/// the same stream as `rand_chacha::ChaCha8Rng` for the same seed (see the module docs), with a
/// buffer of one block.
///
/// Equality compares the key and the position in the stream (the buffer follows from them).
#[derive(Clone)]
pub struct EnvRng {
    /// The 256-bit key (the seed, read little-endian).
    key: [u32; 8],
    /// Counter of the next block to generate (the buffered block is `next_block - 1`).
    next_block: u64,
    /// The current block's words; `buffer[index..]` are still to be handed out.
    buffer: [u32; BLOCK_WORDS],
    /// Next word of `buffer` to hand out; `BLOCK_WORDS` when the buffer is used up (or empty).
    index: u32,
}

impl EnvRng {
    /// Generates the next block into the buffer and rewinds the index to its first word.
    #[inline]
    fn refill(&mut self) {
        chacha8_block(&self.key, self.next_block, &mut self.buffer);
        self.next_block = self.next_block.wrapping_add(1);
        self.index = 0;
    }

    /// Offset from the start of the stream, in 32-bit words (as `ChaCha8Rng::get_word_pos`): the
    /// number of words handed out so far (a `u64` takes two, a byte fill ⌈len/4⌉).
    pub fn word_pos(&self) -> u128 {
        let index = self.index as usize;
        // The buffered block, when words of it are left; else the next one, at its word 0.
        let (block, offset) =
            if index < BLOCK_WORDS { (self.next_block.wrapping_sub(1), index) } else { (self.next_block, 0) };
        u128::from(block) * BLOCK_WORDS as u128 + offset as u128
    }

    /// The seed this generator was built from (as `ChaCha8Rng::get_seed`).
    pub fn seed(&self) -> [u8; 32] {
        let mut seed = [0u8; 32];
        for (bytes, word) in seed.chunks_exact_mut(4).zip(self.key) {
            bytes.copy_from_slice(&word.to_le_bytes());
        }
        seed
    }
}

impl SeedableRng for EnvRng {
    type Seed = [u8; 32];

    /// The generator keyed with `seed` (little-endian words), at block 0 of stream 0.
    #[inline]
    fn from_seed(seed: Self::Seed) -> Self {
        let mut key = [0u32; 8];
        for (word, bytes) in key.iter_mut().zip(seed.chunks_exact(4)) {
            *word = u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
        }
        EnvRng { key, next_block: 0, buffer: [0; BLOCK_WORDS], index: BLOCK_WORDS as u32 }
    }
}

impl TryRng for EnvRng {
    type Error = Infallible;

    /// The next word of the stream.
    #[inline]
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        if self.index as usize >= BLOCK_WORDS {
            self.refill();
        }
        let word = self.buffer[self.index as usize];
        self.index += 1;
        Ok(word)
    }

    /// The next two words, the first one as the low half (across a block boundary too).
    #[inline]
    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        let index = self.index as usize;
        if index + 2 <= BLOCK_WORDS {
            self.index += 2;
            Ok(u64::from(self.buffer[index + 1]) << 32 | u64::from(self.buffer[index]))
        } else {
            let lo = self.try_next_u32()?;
            let hi = self.try_next_u32()?;
            Ok(u64::from(hi) << 32 | u64::from(lo))
        }
    }

    /// `dest` from the next ⌈len/4⌉ words, little-endian; the unused bytes of a last partial word
    /// are discarded.
    #[inline]
    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), Infallible> {
        let mut chunks = dest.chunks_exact_mut(4);
        for chunk in &mut chunks {
            chunk.copy_from_slice(&self.try_next_u32()?.to_le_bytes());
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let n = rest.len();
            rest.copy_from_slice(&self.try_next_u32()?.to_le_bytes()[..n]);
        }
        Ok(())
    }
}

impl PartialEq for EnvRng {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key && self.word_pos() == other.word_pos()
    }
}

impl Eq for EnvRng {}

/// Shows the position in the stream only (not the key or the buffered words).
impl fmt::Debug for EnvRng {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("EnvRng").field("word_pos", &self.word_pos()).finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests;
