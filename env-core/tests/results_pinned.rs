//! The results of the current physics version, pinned.
//!
//! A frozen suite must never change meaning: a change that moves results has to release a new
//! [`PHYSICS_VERSION`] with new suites (docs/physics.md). This test holds the behaviour
//! fingerprint of `examples/fingerprint.rs` to the value recorded for the current version, so that
//! such a change fails here, in CI, instead of silently changing what every published number
//! means. It hashes the exact bits of the trajectory presets' samples and of episodes of every
//! scenario × trajectory preset (observations, rewards, terminations, true states, metrics). It
//! does not hash the example's error-message section: that is wording, not results.
//!
//! On a mismatch, either the change has a bug (it was meant to keep results), or it moves results
//! on purpose: then it bumps [`PHYSICS_VERSION`], releases the `-vN` suites, regenerates the tables,
//! and adds the new version's fingerprints to [`PINNED`]. Run `cargo run -p env-core --release
//! --example fingerprint` before and after the change to see which combination moved.
//!
//! The values hold on x86-64 Linux with glibc, where they were recorded. The kernel's own
//! polynomials give the same bits on every instruction set, but a few paths call the C library
//! (the metrics filter's `tan`, the `exp` and `ln` of the normal draws' rejection steps, the
//! polynomials' fallbacks past 10⁶ rad), which another libm may round differently. Elsewhere the
//! test is ignored.

#[allow(dead_code)]
#[path = "../examples/fingerprint.rs"]
mod fingerprint;

use env_core::PHYSICS_VERSION;

/// (physics version, trajectories, episodes): the example's sections 1 and 3.
const PINNED: &[(u32, u64, u64)] =
    &[(3, 0x96ae_d59e_8c07_8856, 0x374a_5924_f7a7_4a6c), (4, 0xc5ba_fec1_44ad_26fd, 0x9231_bb74_7d8e_b5da)];

#[test]
#[cfg_attr(
    not(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu")),
    ignore = "pinned on x86-64 Linux with glibc; another libm may round tan or exp differently"
)]
fn the_results_of_this_physics_version_are_pinned() {
    let Some(&(_, trajectories, episodes)) = PINNED.iter().find(|(v, ..)| *v == PHYSICS_VERSION) else {
        panic!("physics v{PHYSICS_VERSION} has no pinned fingerprints: add them to PINNED");
    };
    let specs = fingerprint::specs();
    let got = (fingerprint::trajectory_section(&specs), fingerprint::episode_section(&specs));
    assert_eq!(
        got,
        (trajectories, episodes),
        "the results of physics v{PHYSICS_VERSION} moved (trajectories {:016x}, episodes {:016x}; \
         pinned {trajectories:016x}, {episodes:016x}): a change that moves results releases a new \
         physics version and pins it here (see this file's documentation)",
        got.0,
        got.1,
    );
}
