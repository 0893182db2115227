//! Zero-filling the fresh arrays of a step's info, with non-temporal stores where that is faster.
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

/// Total bytes of one zero-fill from which [`zero_bytes`] is asked for streaming stores: above
/// the 0.45 MB of N = 1024, where they were slower, and below the 1.8 MB of N = 4096.
pub const STREAMING_MIN_BYTES: usize = 1 << 20;

/// Writes `len` zero bytes from `dst`: with `streaming` (and on x86-64) the 64-byte blocks of the
/// 16-byte aligned middle with non-temporal stores followed by a store fence, so that the zeros are
/// visible to any thread that synchronizes with this one afterwards; otherwise, and at both ends,
/// as `ptr::write_bytes` (`memset`).
///
/// # Safety
///
/// `dst..dst + len` must be valid for writes and not accessed by anything else during the call.
pub unsafe fn zero_bytes(dst: *mut u8, len: usize, streaming: bool) {
    #[cfg(target_arch = "x86_64")]
    if streaming {
        // SAFETY: the caller's contract; SSE2 is part of the x86-64 baseline.
        unsafe { zero_bytes_streaming(dst, len) };
        return;
    }
    let _ = streaming;
    // SAFETY: the caller's contract.
    unsafe { dst.write_bytes(0, len) };
}

/// [`zero_bytes`] with streaming stores (SSE2 `movntdq`, 16 bytes each, four per cache line).
///
/// # Safety
///
/// As [`zero_bytes`].
#[cfg(target_arch = "x86_64")]
unsafe fn zero_bytes_streaming(dst: *mut u8, len: usize) {
    use std::arch::x86_64::{__m128i, _mm_setzero_si128, _mm_sfence, _mm_stream_si128};
    const BLOCK: usize = 64;
    let head = dst.align_offset(16).min(len);
    let body = (len - head) / BLOCK * BLOCK;
    // SAFETY: every pointer below lies in `dst..dst + len` (the caller's contract): `head`, then
    // `body` bytes in whole 64-byte blocks from the 16-byte aligned `dst + head` (as
    // `_mm_stream_si128` requires), then the remaining `len - head - body` bytes.
    unsafe {
        dst.write_bytes(0, head);
        let start = dst.add(head);
        let zero = _mm_setzero_si128();
        for block in (0..body).step_by(BLOCK) {
            let p = start.add(block);
            _mm_stream_si128(p.cast::<__m128i>(), zero);
            _mm_stream_si128(p.add(16).cast::<__m128i>(), zero);
            _mm_stream_si128(p.add(32).cast::<__m128i>(), zero);
            _mm_stream_si128(p.add(48).cast::<__m128i>(), zero);
        }
        start.add(body).write_bytes(0, len - head - body);
        // Non-temporal stores are weakly ordered: fence them before anything that publishes the
        // array to another thread (the end of the zero-fill task, under a lock).
        _mm_sfence();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exactly the bytes asked for are zeroed, for every alignment of the start and for lengths
    /// that end inside the head, in the middle of a block, and after many blocks, both ways.
    #[test]
    fn zeroes_exactly_the_range() {
        let mut buffer = vec![0xAAu8; 4096 + 256];
        for streaming in [false, true] {
            for start in 0..40 {
                for len in (0..200).chain([1000, 4000, 4095]) {
                    buffer.fill(0xAA);
                    // SAFETY: `start + len` <= 40 + 4095 < the buffer's length; nothing else
                    // accesses it.
                    unsafe { zero_bytes(buffer.as_mut_ptr().add(start), len, streaming) };
                    let (before, rest) = buffer.split_at(start);
                    let (zeroed, after) = rest.split_at(len);
                    assert!(before.iter().all(|&b| b == 0xAA), "start {start} len {len} {streaming}");
                    assert!(zeroed.iter().all(|&b| b == 0), "start {start} len {len} {streaming}");
                    assert!(after.iter().all(|&b| b == 0xAA), "start {start} len {len} {streaming}");
                }
            }
        }
    }
}
