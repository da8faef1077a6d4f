#![no_main]
//! Any bytes parsed as a KITTI times.txt: stamps or an error, never a panic.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = slamboard_evaluator::formats::parse_times_reader("times.txt", data, 10_000);
});
