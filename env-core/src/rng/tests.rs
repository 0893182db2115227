//! [`EnvRng`] against `rand_chacha::ChaCha8Rng` (the stream it must reproduce) and against the
//! published ChaCha test vectors.

use proptest::prelude::*;
use proptest::test_runner::Config;
use rand::rand_core::{Rng, SeedableRng};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::*;

/// proptest's configuration with `default` cases, or `PROPTEST_CASES` when it is set.
fn cases(default: u32) -> Config {
    let cases = std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default);
    Config { cases, ..Config::default() }
}

/// Bytes from a hex string (test vectors).
fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

/// Little-endian bytes of a block.
fn block_bytes(words: &[u32; BLOCK_WORDS]) -> Vec<u8> {
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

/// RFC 7539 §2.1.1: the quarter-round test vector, in every column (lane) of the rows.
#[test]
fn quarter_round_matches_rfc7539() {
    let row = |w: u32| Row::from_array([w, w ^ 1, w, w]);
    let (mut a, mut b, mut c, mut d) =
        (row(0x1111_1111), row(0x0102_0304), row(0x9b8d_6f43), row(0x0123_4567));
    quarter_rounds(&mut a, &mut b, &mut c, &mut d);
    for lane in [0, 2, 3] {
        let column = [a.to_array()[lane], b.to_array()[lane], c.to_array()[lane], d.to_array()[lane]];
        assert_eq!(column, [0xea2a_92f4, 0xcb1c_f8ce, 0x4581_472e, 0x5881_c4bb], "lane {lane}");
    }
    // Lane 1 started from other words: the lanes are independent.
    assert_ne!(a.to_array()[1], 0xea2a_92f4);
}

/// RFC 7539 §2.3.2: the ChaCha20 block for key 00..1f, nonce 00:00:00:09:00:00:00:4a:00:00:00:00
/// and counter 1. Its 32-bit counter and 96-bit nonce map onto the 64-bit counter and stream
/// words: counter = nonce word 0 << 32 | 1, stream = nonce words 1-2.
#[test]
fn chacha20_block_matches_rfc7539() {
    let key: [u32; 8] =
        std::array::from_fn(|i| u32::from_le_bytes(std::array::from_fn(|j| (4 * i + j) as u8)));
    let mut out = [0u32; BLOCK_WORDS];
    chacha_block(&key, 0x0900_0000 << 32 | 1, 0x4a00_0000, 10, &mut out);
    let expected = [
        0xe4e7_f110,
        0x1559_3bd1,
        0x1fdd_0f50,
        0xc471_20a3,
        0xc7f4_d1c7,
        0x0368_c033,
        0x9aaa_2204,
        0x4e6c_d4c3,
        0x4664_82d2,
        0x09aa_9f07,
        0x05d7_c214,
        0xa202_8bd9,
        0xd19c_12b5,
        0xb94e_16de,
        0xe883_d0cb,
        0x4e3c_50a2,
    ];
    assert_eq!(out, expected);
}

/// draft-strombergson-chacha-test-vectors TC1 (8 rounds, 256-bit all-zero key, all-zero IV): the
/// first two blocks of the ChaCha8 key stream, from the generator itself.
#[test]
fn chacha8_key_stream_matches_the_published_vector() {
    let mut rng = EnvRng::from_seed([0; 32]);
    let mut bytes = [0u8; 128];
    rng.fill_bytes(&mut bytes);
    let expected = hex(concat!(
        "3e00ef2f895f40d67f5bb8e81f09a5a12c840ec3ce9a7f3b181be188ef711a1e",
        "984ce172b9216f419f445367456d5619314a42a3da86b001387bfdb80e0cfe42",
        "d2aefa0deaa5c151bf0adb6c01f2a5adc0fd581259f9a2aadcf20f8fd566a26b",
        "5032ec38bbc5da98ee0c6f568b872a65a08abf251deb21bb4b56e5d8821e68aa",
    ));
    assert_eq!(bytes.as_slice(), expected.as_slice());
}

/// The block function is the one rand_chacha buffers four of: block `n` of a seed is words
/// `16n..16n+16` of `ChaCha8Rng`'s stream.
#[test]
fn blocks_are_rand_chachas_blocks() {
    let mut reference = ChaCha8Rng::seed_from_u64(11);
    let key = EnvRng::seed_from_u64(11).key;
    for n in 0..9 {
        let mut out = [0u32; BLOCK_WORDS];
        chacha_block(&key, n, 0, CHACHA8_DOUBLE_ROUNDS, &mut out);
        let expected: [u32; BLOCK_WORDS] = std::array::from_fn(|_| reference.next_u32());
        assert_eq!(block_bytes(&out), block_bytes(&expected), "block {n}");
    }
}

/// A generator one-fifth the size of `ChaCha8Rng` (the point of it).
#[test]
fn it_buffers_one_block() {
    assert!(std::mem::size_of::<EnvRng>() <= 112, "{} bytes", std::mem::size_of::<EnvRng>());
    assert!(std::mem::size_of::<EnvRng>() < std::mem::size_of::<ChaCha8Rng>());
}

/// Millions of words in one stream, through `next_u64` at every parity of the word position (so
/// that a `u64` straddles every block boundary in both phases) and `next_u32`.
#[test]
fn long_streams_match() {
    for (seed, skip) in [(0u64, 0usize), (1, 1), (u64::MAX, 15), (0x5eed, 17)] {
        let (mut ours, mut reference) = (EnvRng::seed_from_u64(seed), ChaCha8Rng::seed_from_u64(seed));
        for _ in 0..skip {
            assert_eq!(ours.next_u32(), reference.next_u32());
        }
        for i in 0..1_000_000 {
            assert_eq!(ours.next_u64(), reference.next_u64(), "seed {seed} skip {skip} u64 {i}");
        }
        for i in 0..1_000_000 {
            assert_eq!(ours.next_u32(), reference.next_u32(), "seed {seed} skip {skip} u32 {i}");
        }
        assert_eq!(ours.word_pos(), reference.get_word_pos());
    }
}

/// The draws the environment makes (uniform f64, normal, bool, ranges) are the same values.
#[test]
fn distributions_draw_the_same_values() {
    let (mut ours, mut reference) = (EnvRng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
    for _ in 0..10_000 {
        assert_eq!(ours.random::<f64>().to_bits(), reference.random::<f64>().to_bits());
        let (a, b): (f64, f64) = (ours.sample(StandardNormal), reference.sample(StandardNormal));
        assert_eq!(a.to_bits(), b.to_bits());
        assert_eq!(ours.random::<bool>(), reference.random::<bool>());
        assert_eq!(ours.random_range(0.0..2.0f64).to_bits(), reference.random_range(0.0..2.0f64).to_bits());
        assert_eq!(ours.random_range(3..17u32), reference.random_range(3..17u32));
    }
}

/// A clone continues the same stream; equality follows the position, not the buffer.
#[test]
fn clones_and_equality_follow_the_position() {
    let mut a = EnvRng::seed_from_u64(9);
    let fresh = a.clone();
    assert_eq!(a, fresh);
    a.next_u32();
    assert_ne!(a, fresh);
    let mut b = a.clone();
    assert_eq!(a, b);
    assert_eq!(a.next_u64(), b.next_u64());
    assert_eq!(a, b);
    assert_ne!(EnvRng::seed_from_u64(1), EnvRng::seed_from_u64(2));
    assert_eq!(a.seed(), ChaCha8Rng::seed_from_u64(9).get_seed());
    assert_eq!(format!("{fresh:?}"), "EnvRng { word_pos: 0, .. }");
}

/// One call on both generators.
#[derive(Clone, Debug)]
enum Op {
    U32,
    U64,
    /// `fill_bytes` of this many bytes (0 included: it consumes nothing).
    Fill(usize),
    /// Several `next_u64` in a row (long runs cross many boundaries cheaply).
    U64s(usize),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => Just(Op::U32),
        4 => Just(Op::U64),
        2 => (0usize..=9).prop_map(Op::Fill),
        1 => (10usize..=300).prop_map(Op::Fill),
        1 => (1usize..=5000).prop_map(Op::U64s),
    ]
}

/// Seeds from both constructors.
fn seeded() -> impl Strategy<Value = (EnvRng, ChaCha8Rng)> {
    prop_oneof![
        any::<u64>().prop_map(|s| (EnvRng::seed_from_u64(s), ChaCha8Rng::seed_from_u64(s))),
        any::<[u8; 32]>().prop_map(|s| (EnvRng::from_seed(s), ChaCha8Rng::from_seed(s))),
    ]
}

proptest! {
    #![proptest_config(cases(256))]

    /// Any interleaving of `next_u32`, `next_u64` and `fill_bytes` of any length gives the same
    /// values and leaves both at the same word position, after every call.
    #[test]
    fn interleavings_match_rand_chacha((mut ours, mut reference) in seeded(), ops in prop::collection::vec(op(), 1..200)) {
        let (mut a, mut b) = (vec![0u8; 300], vec![0u8; 300]);
        for (i, op) in ops.iter().enumerate() {
            match *op {
                Op::U32 => prop_assert_eq!(ours.next_u32(), reference.next_u32(), "op {}", i),
                Op::U64 => prop_assert_eq!(ours.next_u64(), reference.next_u64(), "op {}", i),
                Op::Fill(n) => {
                    // Different prior contents: a byte left unwritten would show.
                    a[..n].fill(0x00);
                    b[..n].fill(0xff);
                    ours.fill_bytes(&mut a[..n]);
                    reference.fill_bytes(&mut b[..n]);
                    prop_assert_eq!(&a[..n], &b[..n], "op {} fill {}", i, n);
                }
                Op::U64s(n) => {
                    for k in 0..n {
                        prop_assert_eq!(ours.next_u64(), reference.next_u64(), "op {} u64 {}", i, k);
                    }
                }
            }
            prop_assert_eq!(ours.word_pos(), reference.get_word_pos(), "op {} {:?}", i, op);
            // A clone taken anywhere continues identically.
            prop_assert_eq!(ours.clone().next_u64(), reference.clone().next_u64());
        }
    }
}
