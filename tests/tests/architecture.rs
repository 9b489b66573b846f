//! The crate graph: every workspace crate depends only on the crates that
//! ARCHITECTURE.md allows it (in particular `pipeline` on none of them).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_owned()
}

fn allowed_edges() -> BTreeMap<String, BTreeSet<String>> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let block = text.split("```text").nth(1).unwrap().split("```").next().unwrap();
    block
        .lines()
        .filter_map(|l| l.split_once("->"))
        .map(|(a, b)| (a.trim().to_owned(), b.split(',').map(|s| s.trim().to_owned()).filter(|s| !s.is_empty()).collect()))
        .collect()
}

#[test]
fn crate_graph_has_only_allowed_edges() {
    let allowed = allowed_edges();
    let crates: BTreeSet<String> = allowed.keys().cloned().collect();
    let ws: toml::Table = toml::from_str(&std::fs::read_to_string(root().join("Cargo.toml")).unwrap()).unwrap();
    let members = ws["workspace"]["members"].as_array().unwrap();
    assert!(members.len() >= 4);
    for m in members {
        let dir = root().join(m.as_str().unwrap());
        let manifest: toml::Table = toml::from_str(&std::fs::read_to_string(dir.join("Cargo.toml")).unwrap()).unwrap();
        let name = manifest["package"]["name"].as_str().unwrap().to_owned();
        let ok = allowed.get(&name).unwrap_or_else(|| panic!("crate `{name}` is not listed in ARCHITECTURE.md"));
        // Normal and build dependencies count; dev-dependencies (tests) may reach further.
        for section in ["dependencies", "build-dependencies"] {
            let Some(deps) = manifest.get(section).and_then(|d| d.as_table()) else { continue };
            for dep in deps.keys() {
                if crates.contains(dep) {
                    assert!(ok.contains(dep), "`{name}` depends on `{dep}`, which ARCHITECTURE.md does not allow");
                }
            }
        }
    }
}
