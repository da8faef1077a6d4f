//! Helpers shared by slamboard's end-to-end test binaries.

use std::path::PathBuf;

/// Path of a file of the real test data (`../shared/data/real` beside the repository).
///
/// # Panics
/// When the data directory is missing: the tests need it and must not pass without it.
pub fn real_data(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real");
    assert!(
        dir.is_dir(),
        "the real test data must be at {} (../shared/data/real beside the repository)",
        dir.display()
    );
    dir.join(name)
}
