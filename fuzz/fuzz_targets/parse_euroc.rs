#![no_main]
//! Any bytes parsed as euroc: a trajectory or an error naming file and line, never a panic;
//! a parsed trajectory evaluates against itself without panicking.
use libfuzzer_sys::fuzz_target;
use slamboard_evaluator::formats::{parse_reader, Format};

fuzz_target!(|data: &[u8]| {
    if let Ok(p) = parse_reader("fuzz.txt", data, Format::Euroc, 10_000) {
        let _ = slamboard_evaluator::evaluate(&p.trajectory, &p.trajectory, &slamboard_evaluator::Params::default());
    }
});
