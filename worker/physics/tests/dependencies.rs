//! The dependency rule of ARCHITECTURE.md ("Dependency rules"), checked: the physics crate
//! is numerics only, and the plot crate draws without any of the service's machinery.
//! Reads `cargo tree` of the workspace (normal edges: what the library links, not its
//! tests' or benches' tools).

use std::process::Command;

/// The packages `package`'s library links, by name.
fn linked(package: &str) -> Vec<String> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let out = Command::new(env!("CARGO"))
        .current_dir(root)
        .args(["tree", "--offline", "-e", "normal", "--prefix", "none"])
        .args(["-f", "{p}", "-p", package])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect();
    names.sort();
    names.dedup();
    names
}

/// Crates of the service side: async runtime, HTTP, SQL, serialisation, and our own
/// service crates.
const SERVICE: &[&str] = &[
    "tokio",
    "axum",
    "hyper",
    "tower",
    "reqwest",
    "sqlx",
    "serde",
    "serde_json",
    "proto",
    "worker",
    "coordinator",
];

fn offenders(package: &str) -> Vec<String> {
    linked(package)
        .into_iter()
        .filter(|n| SERVICE.contains(&n.as_str()) || n.starts_with("sqlx-"))
        .collect()
}

#[test]
fn physics_links_numerics_only() {
    let linked = linked("physics");
    // The tree was read (a wrong package name or an empty output would pass vacuously).
    assert!(linked.iter().any(|n| n == "physics"), "{linked:?}");
    assert!(linked.iter().any(|n| n == "rustfft"), "{linked:?}");
    assert_eq!(offenders("physics"), Vec::<String>::new());
}

#[test]
fn plot_links_no_service_crate() {
    let linked = linked("plot");
    assert!(linked.iter().any(|n| n == "plotters"), "{linked:?}");
    assert_eq!(offenders("plot"), Vec::<String>::new());
}

#[test]
fn the_check_sees_a_service_crate() {
    // The worker links tokio and serde: the same check must name them, or it proves nothing.
    let bad = offenders("worker");
    assert!(bad.iter().any(|n| n == "tokio"), "{bad:?}");
    assert!(bad.iter().any(|n| n == "serde"), "{bad:?}");
}
