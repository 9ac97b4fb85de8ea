//! Rules of ARCHITECTURE.md checked on the coordinator's source:
//! - its modules import each other without cycles (`crate::a` in `b` is an edge b -> a);
//! - it never simulates: no path into the physics crate's simulation appears in it (it
//!   validates experiments and draws; spectra come from workers);
//! - both services serve through `net` (its timeouts, limits and TLS): no `axum::serve` in
//!   the coordinator's or the worker's source.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn src() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// The library's source lines that are code: comments dropped, and everything from a
/// file's `#[cfg(test)]` on (unit tests may reach anywhere).
/// Each with its line number.
fn code_lines(path: &Path) -> Vec<(usize, String)> {
    let text = std::fs::read_to_string(path).expect("read source");
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]") {
            break;
        }
        if t.starts_with("//") {
            continue;
        }
        out.push((n + 1, line.split("//").next().unwrap_or("").to_owned()));
    }
    out
}

/// The library's top-level modules (`src/x.rs` or `src/x/`), `cli` (the binary's) aside.
fn modules() -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for entry in std::fs::read_dir(src()).expect("read src") {
        let path = entry.expect("entry").path();
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        if !matches!(name, "lib" | "main" | "cli") {
            out.insert(name.to_owned());
        }
    }
    out
}

/// Which module of the crate `crate::NAME` is: a module, or a crate-root re-export.
fn target(name: &str, mods: &BTreeSet<String>) -> Option<String> {
    let name = match name {
        "App" | "Config" => "app",
        "serve" => "api",
        "Error" | "Result" => "error",
        n => n,
    };
    mods.contains(name).then(|| name.to_owned())
}

fn import_graph() -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules();
    let mut graph: BTreeMap<String, BTreeSet<String>> =
        mods.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
    let mut files = Vec::new();
    sources(&src(), &mut files);
    for file in files {
        let rel = file.strip_prefix(src()).expect("under src");
        let first = rel.components().next().expect("component");
        let top = Path::new(first.as_os_str())
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("")
            .to_owned();
        if !mods.contains(&top) {
            continue;
        }
        for (_, line) in code_lines(&file) {
            for (i, _) in line.match_indices("crate::") {
                let rest = &line[i + "crate::".len()..];
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                // `crate::{a, b}` imports: every name in the braces.
                let names: Vec<String> = if let Some(inner) = rest.strip_prefix('{') {
                    inner
                        .split('}')
                        .next()
                        .unwrap_or("")
                        .split(',')
                        .map(|n| n.trim().split("::").next().unwrap_or("").to_owned())
                        .collect()
                } else {
                    vec![name]
                };
                for n in names {
                    if let Some(t) = target(&n, &mods) {
                        if t != top {
                            graph.get_mut(&top).expect("module").insert(t);
                        }
                    }
                }
            }
        }
    }
    graph
}

/// A cycle of `graph`, if any, as the modules along it.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(node.to_owned(), 1);
        path.push(node.to_owned());
        for next in &graph[node] {
            match state.get(next.as_str()).copied().unwrap_or(0) {
                1 => {
                    let at = path.iter().position(|p| p == next).unwrap_or(0);
                    let mut c = path[at..].to_vec();
                    c.push(next.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(next, graph, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(node.to_owned(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if state.get(node.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(node, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn modules_import_each_other_without_cycles() {
    let graph = import_graph();
    // The scan sees edges (an empty graph would pass vacuously).
    assert!(graph["jobs"].contains("store"), "{graph:?}");
    assert!(graph["api"].contains("app"), "{graph:?}");
    if let Some(c) = cycle(&graph) {
        panic!("import cycle: {}\n{graph:#?}", c.join(" -> "));
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (a, b) in [("api", "app"), ("app", "jobs"), ("jobs", "api")] {
        g.entry(a.into()).or_default().insert(b.into());
        g.entry(b.into()).or_default();
    }
    assert_eq!(
        cycle(&g),
        Some(vec![
            "api".into(),
            "app".into(),
            "jobs".into(),
            "api".into()
        ])
    );
}

#[test]
fn both_services_serve_through_net() {
    let worker_src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../worker/src");
    let mut files = Vec::new();
    sources(&src(), &mut files);
    let coordinator_files = files.len();
    sources(&worker_src, &mut files);
    assert!(
        files.len() > coordinator_files + 10,
        "{} files",
        files.len()
    );
    let mut found = Vec::new();
    let mut hardened = 0;
    for file in &files {
        for (n, line) in code_lines(file) {
            if line.contains("axum::serve") || line.contains("hyper::server") {
                found.push(format!("{}:{n}: {}", file.display(), line.trim()));
            }
            if line.contains("net::harden(") {
                hardened += 1;
            }
        }
    }
    assert!(found.is_empty(), "served around net:\n{}", found.join("\n"));
    // The coordinator's router, its bench stand-in and the worker's router.
    assert!(hardened >= 3, "net::harden called {hardened} times");
}

#[test]
fn the_coordinator_never_simulates() {
    // Paths into the simulation; validation (`worker::wire`, `physics::Experiment`) and the
    // spectrum's types (`physics::spectrum::Grid`) are allowed.
    let forbidden = [
        "physics::dem",
        "physics::evaluation",
        "worker::dem",
        "worker::evaluation",
        "PreparedExperiment",
        "PreparedColumn",
        "prepare_column",
        "simulate_chain",
        "band_energy(",
    ];
    let mut files = Vec::new();
    sources(&src(), &mut files);
    let mut found = Vec::new();
    for file in &files {
        for (n, line) in code_lines(file) {
            for f in forbidden {
                if line.contains(f) {
                    found.push(format!("{}:{n}: {}", file.display(), line.trim()));
                }
            }
        }
    }
    assert!(files.len() > 20, "{} files scanned", files.len());
    assert!(
        found.is_empty(),
        "the coordinator simulates:\n{}",
        found.join("\n")
    );
}
