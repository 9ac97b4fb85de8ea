//! Rebuilds the crate when a migration changes: `sqlx::migrate!("../migrations")` embeds
//! the files at compile time.

fn main() {
    println!("cargo:rerun-if-changed=../migrations");
}
