//! slamboard's server crate: the command line, and (as it grows) the HTTP app, database,
//! queue and worker. Scores come only from `slamboard-evaluator`.

pub mod cli;
