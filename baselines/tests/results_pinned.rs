//! The closed-loop results of the current physics version, pinned: the sibling of env-core's
//! `tests/results_pinned.rs` for the reference controllers.
//!
//! It holds the behaviour fingerprint of `examples/closed_loop_fingerprint.rs` (every scenario ×
//! controller preset through the closed loop, `evaluate` on two threads, the residual action mode
//! of one environment and of batches in every autoreset mode) to the value recorded for the
//! current [`PHYSICS_VERSION`]. A change that moves these results fails here: if it was meant to
//! keep them, it has a bug; if it moves them on purpose (new physics, a changed controller
//! preset), it releases new suites or presets as docs/physics.md and docs/controllers.md say and
//! pins the new value in [`PINNED`]. `cargo run -p baselines --release --example
//! closed_loop_fingerprint` prints the hash of every combination, to find which one moved.
//!
//! The value holds on x86-64 Linux with glibc, where it was recorded: the controllers call the C
//! library's `atan2`, `exp` and `expm1`, which another libm may round differently. Elsewhere the
//! test is ignored.

#[allow(dead_code)]
#[path = "../examples/closed_loop_fingerprint.rs"]
mod closed_loop_fingerprint;

use closed_loop_fingerprint as fp;
use env_core::fingerprint::Fnv;
use env_core::PHYSICS_VERSION;

/// (physics version, the example's total fingerprint). v3's was 693087e43df1574d until
/// `Env::last_episode_metrics` stopped reporting an ended episode once the next one has stepped
/// (the residual section hashes it after such steps); the old code hashing only the metrics of
/// ended episodes gives this value too, so no result moved.
const PINNED: &[(u32, u64)] = &[(3, 0x38c2_2ff7_85ef_5979), (4, 0x6c58_1235_51e7_f290)];

#[test]
#[cfg_attr(
    not(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu")),
    ignore = "pinned on x86-64 Linux with glibc; another libm may round atan2 or exp differently"
)]
fn the_closed_loop_results_of_this_physics_version_are_pinned() {
    let Some(&(_, pinned)) = PINNED.iter().find(|(v, _)| *v == PHYSICS_VERSION) else {
        panic!("physics v{PHYSICS_VERSION} has no pinned closed-loop fingerprint: add it to PINNED");
    };
    let specs = fp::specs();
    let mut total = Fnv::new();
    for part in
        [fp::closed_loop_section(&specs), fp::residual_env_section(&specs), fp::residual_batch_section()]
    {
        total.u64(part);
    }
    assert_eq!(
        total.0, pinned,
        "the closed-loop results of physics v{PHYSICS_VERSION} moved ({:016x}, pinned {pinned:016x}): a \
         change that moves results releases new suites or presets and pins them here (see this \
         file's documentation)",
        total.0,
    );
}
