//! Filling the fresh arrays of a step's info, with non-temporal stores where that is faster.
//!
//! A step of the vector env zero-fills about 443 bytes per environment of info arrays (the reset
//! rows' true parameters and the ended episodes' metrics, with their masks: 7.2 MB at
//! N = 16384), of which it then writes a few rows. At large N the step streams far more memory
//! than the last-level cache holds (1.8 KB of state per environment, the outputs, the info), so
//! that memory is no longer cached when it is zeroed: ordinary stores first read every cache line
//! they write (read for ownership), and the zeroed lines then push the batch's state out of the
//! cache. Non-temporal (streaming) stores write the lines without reading them and bypass the
//! cache. glibc's `memset` switches to them only beyond 3/4 of the shared cache per call (192 MiB
//! here), while the info is many calls of 16 KB to 400 KB each.
//!
//! Measured on the 2-core EPYC (32 MiB L3) with `SphericalVectorEnv.step` on one thread, CPU time
//! per step, interleaved runs: at N = 16384 the zero-fill went from 644 to 284 µs (profile), the
//! step from 12357 to 11922 µs (medians of 7); at N = 4096 (1.8 MB) 2533 → 2398 µs (medians of
//! 9, within the spread); but at N = 1024 (0.45 MB, cache-resident) the streaming stores cost
//! 553 → 578 µs and at N = 256 147 → 158 µs, since the zeroed lines are written again and read
//! right after. Hence the threshold [`STREAMING_MIN_BYTES`] on the bytes one info zero-fills.

/// Total bytes of one info's fill from which [`fill_bytes`] is asked for streaming stores: above
/// the 0.45 MB of N = 1024, where they were slower, and below the 1.8 MB of N = 4096.
pub const STREAMING_MIN_BYTES: usize = 1 << 20;

/// Writes `len` bytes `byte` from `dst`: with `streaming` (and on x86-64) the 64-byte blocks of
/// the 16-byte aligned middle with non-temporal stores followed by a store fence, so that they are
/// visible to any thread that synchronizes with this one afterwards; otherwise, and at both ends,
/// as `ptr::write_bytes` (`memset`).
///
/// # Safety
///
/// `dst..dst + len` must be valid for writes and not accessed by anything else during the call.
pub unsafe fn fill_bytes(dst: *mut u8, len: usize, byte: u8, streaming: bool) {
    #[cfg(target_arch = "x86_64")]
    if streaming {
        // SAFETY: the caller's contract; SSE2 is part of the x86-64 baseline.
        unsafe { fill_bytes_streaming(dst, len, byte) };
        return;
    }
    let _ = streaming;
    // SAFETY: the caller's contract.
    unsafe { dst.write_bytes(byte, len) };
}

/// [`fill_bytes`] with streaming stores (SSE2 `movntdq`, 16 bytes each, four per cache line).
///
/// # Safety
///
/// As [`fill_bytes`].
#[cfg(target_arch = "x86_64")]
unsafe fn fill_bytes_streaming(dst: *mut u8, len: usize, byte: u8) {
    use std::arch::x86_64::{__m128i, _mm_set1_epi8, _mm_sfence, _mm_stream_si128};
    const BLOCK: usize = 64;
    let head = dst.align_offset(16).min(len);
    let body = (len - head) / BLOCK * BLOCK;
    // SAFETY: every pointer below lies in `dst..dst + len` (the caller's contract): `head`, then
    // `body` bytes in whole 64-byte blocks from the 16-byte aligned `dst + head` (as
    // `_mm_stream_si128` requires), then the remaining `len - head - body` bytes.
    unsafe {
        dst.write_bytes(byte, head);
        let start = dst.add(head);
        let value = _mm_set1_epi8(byte as i8);
        for block in (0..body).step_by(BLOCK) {
            let p = start.add(block);
            _mm_stream_si128(p.cast::<__m128i>(), value);
            _mm_stream_si128(p.add(16).cast::<__m128i>(), value);
            _mm_stream_si128(p.add(32).cast::<__m128i>(), value);
            _mm_stream_si128(p.add(48).cast::<__m128i>(), value);
        }
        start.add(body).write_bytes(byte, len - head - body);
        // Non-temporal stores are weakly ordered: fence them before anything that publishes the
        // array to another thread (the end of the zero-fill task, under a lock).
        _mm_sfence();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exactly the bytes asked for are filled, for every alignment of the start and for lengths
    /// that end inside the head, in the middle of a block, and after many blocks, both ways, with
    /// the two bytes the info uses (0 and a bool's 1) and one with its high bit set.
    #[test]
    fn fills_exactly_the_range() {
        let mut buffer = vec![0xAAu8; 4096 + 256];
        for streaming in [false, true] {
            for byte in [0u8, 1, 0x80] {
                for start in 0..40 {
                    for len in (0..200).chain([1000, 4000, 4095]) {
                        buffer.fill(0xAA);
                        // SAFETY: `start + len` <= 40 + 4095 < the buffer's length; nothing else
                        // accesses it.
                        unsafe { fill_bytes(buffer.as_mut_ptr().add(start), len, byte, streaming) };
                        let (before, rest) = buffer.split_at(start);
                        let (filled, after) = rest.split_at(len);
                        let case = format!("start {start} len {len} byte {byte} streaming {streaming}");
                        assert!(before.iter().all(|&b| b == 0xAA), "{case}");
                        assert!(filled.iter().all(|&b| b == byte), "{case}");
                        assert!(after.iter().all(|&b| b == 0xAA), "{case}");
                    }
                }
            }
        }
    }
}
