//! The coordinator: Powell searches over layer densities (SPEC section 7).

pub mod powell;
