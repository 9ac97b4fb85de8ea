//! The coordinator: Powell searches over layer densities (SPEC section 7).
