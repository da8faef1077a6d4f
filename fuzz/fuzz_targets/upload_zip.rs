#![no_main]
//! Any bytes uploaded as `results.zip` to a three-sequence track: expanded (zip limits,
//! symlinks, ratios) and validated like a real upload. The answer is a list of accepted files
//! or a 4xx naming the problem: never a panic, never a 5xx.
use std::sync::LazyLock;

use libfuzzer_sys::fuzz_target;
use slamboard_server::store::Store;
use slamboard_server::upload::{
    ExpectedSequence, FileRules, IncomingFile, expand, validate_submission,
};

static STORE: LazyLock<(tempfile::TempDir, Store)> = LazyLock::new(|| {
    let dir = tempfile::tempdir().expect("temp dir");
    let store = Store::open(dir.path()).expect("store");
    (dir, store)
});

fuzz_target!(|data: &[u8]| {
    let store = &STORE.1;
    let sequences: Vec<ExpectedSequence> = ["seq01", "seq02", "kitti00"]
        .iter()
        .enumerate()
        .map(|(i, slug)| ExpectedSequence {
            id: i as i64 + 1,
            slug: (*slug).to_owned(),
            gt_poses: (i == 2).then_some(5),
        })
        .collect();
    let upload = store.write_temp(data, 1 << 20).expect("temp file");
    let files = vec![IncomingFile {
        name: "results.zip".to_owned(),
        upload,
    }];
    let checked = expand(store, files, 4 << 20).and_then(|f| validate_submission(&sequences, f, FileRules { max_poses: 10_000, robustness_mode: Default::default() }));
    if let Err(e) = checked {
        let status = e.status_and_code().0;
        assert!(status.is_client_error(), "{status}: {e}");
    }
});
