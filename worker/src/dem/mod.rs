//! Discrete element simulation of the FCC bead column (SPEC sections 1-4).

mod recording;

pub use recording::Recording;
