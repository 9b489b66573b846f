//! The pipeline must run on the real harvester: it may not depend on the twin's
//! scenes, render, sim or scenarios crates (docs/design.md §1, ARCHITECTURE edges).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

const FORBIDDEN: [&str; 5] = ["scenes", "render", "sim", "scenarios", "e2e-tests"];

#[test]
fn pipeline_depends_on_no_twin_crate() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    let mut checked = 0;
    for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
        if let Some(deps) = doc.get(section).and_then(|v| v.as_table()) {
            for (name, spec) in deps {
                checked += 1;
                // A renamed dependency names its package in `package = "..."`.
                let package = spec.get("package").and_then(|p| p.as_str()).unwrap_or(name);
                assert!(!FORBIDDEN.contains(&package), "pipeline/{section} depends on `{package}`");
            }
        }
    }
    assert!(doc.get("target").is_none(), "target-specific dependencies must be checked too");
    assert!(checked > 3, "no dependencies found in {path}: the check read the wrong file");
}
