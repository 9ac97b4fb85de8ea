//! The `coordinator` command line (issue 5 builds it out).

fn main() {}
