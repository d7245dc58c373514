//! The layers of ARCHITECTURE.md, checked against the code: every `crate::<module>` path in
//! `src/` (comments left out) must be an edge the table "Layers" allows, and the table itself
//! must point one way (a layer uses only layers above it).

use std::collections::BTreeMap;

use crate::repo;

/// The layer table of ARCHITECTURE.md: (layer, the layers it may use), top of the table first.
fn layer_table(doc: &str) -> Vec<(String, Vec<String>)> {
    let section = doc
        .split("\n## Layers\n")
        .nth(1)
        .expect("ARCHITECTURE.md has a section \"Layers\"");
    let section = section.split("\n## ").next().unwrap_or(section);
    let name = |cell: &str| cell.trim().trim_matches('`').to_string();
    section
        .lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').collect();
            let uses = cells
                .get(1)
                .map(|c| c.split(',').map(name).filter(|s| !s.is_empty()).collect())
                .unwrap_or_default();
            (name(cells[0]), uses)
        })
        .collect()
}

/// The module (layer) of a file under `src/`: its first path component.
fn layer_of(rel: &str) -> String {
    rel.split('/')
        .next()
        .unwrap_or(rel)
        .trim_end_matches(".rs")
        .to_string()
}

/// Every `crate::<module>` edge of the given files (path under `src/`, text): (from, to) with
/// the first file and line that makes it. Comment lines are left out.
fn edges(files: &[(String, String)]) -> BTreeMap<(String, String), String> {
    let mut out = BTreeMap::new();
    for (rel, text) in files {
        let from = layer_of(rel);
        for (n, line) in text.lines().enumerate() {
            let code = line.trim_start();
            if code.starts_with("//") {
                continue;
            }
            let code = code.split(" // ").next().unwrap_or(code);
            let mut rest = code;
            while let Some(k) = rest.find("crate::") {
                let after = &rest[k + "crate::".len()..];
                let to: String = after
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                let is_path = k == 0
                    || !rest[..k]
                        .chars()
                        .last()
                        .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '$');
                if is_path && !to.is_empty() && to != from {
                    out.entry((from.clone(), to))
                        .or_insert_with(|| format!("src/{rel}:{}", n + 1));
                }
                rest = after;
            }
        }
    }
    out
}

/// The edges the table does not allow, as messages.
fn violations(
    table: &[(String, Vec<String>)],
    edges: &BTreeMap<(String, String), String>,
) -> Vec<String> {
    let allowed: BTreeMap<&str, &Vec<String>> =
        table.iter().map(|(l, u)| (l.as_str(), u)).collect();
    let mut bad = Vec::new();
    for ((from, to), at) in edges {
        match allowed.get(from.as_str()) {
            None => bad.push(format!("{at}: layer {from} is not in the table")),
            Some(uses) if !uses.contains(to) => bad.push(format!(
                "{at}: {from} uses {to}, which the table does not allow"
            )),
            Some(_) => {}
        }
    }
    bad
}

#[test]
fn the_layer_table_points_one_way() {
    let doc = std::fs::read_to_string(repo().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let table = layer_table(&doc);
    assert!(table.len() >= 8, "{table:?}");
    for (k, (layer, uses)) in table.iter().enumerate() {
        for u in uses {
            let pos = table.iter().position(|(l, _)| l == u);
            assert!(
                pos.is_some_and(|p| p < k),
                "{layer} may use {u}, which is not above it in the table"
            );
        }
    }
}

#[test]
fn every_import_of_src_follows_the_layers() {
    let doc = std::fs::read_to_string(repo().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let table = layer_table(&doc);
    // lib.rs declares the modules and main.rs uses the library from outside.
    let files: Vec<(String, String)> = crate::source_files()
        .into_iter()
        .filter(|(rel, _)| rel != "lib.rs" && rel != "main.rs")
        .collect();
    assert!(files.len() > 30, "src/ read");
    let e = edges(&files);
    assert!(
        e.contains_key(&("cli".to_string(), "core".to_string())),
        "the scan finds edges"
    );
    let bad = violations(&table, &e);
    assert!(
        bad.is_empty(),
        "edges against ARCHITECTURE.md's layers:\n{}",
        bad.join("\n")
    );
    // Every module of src/ is a layer of the table.
    for (rel, _) in &files {
        let l = layer_of(rel);
        assert!(
            table.iter().any(|(t, _)| *t == l),
            "src/{rel}: {l} is not in the table"
        );
    }
}

/// A planted upward import (core using learn, as core/world.rs once did) and a cycle (msg
/// using core, while core uses msg) both fail; comments and doc links do not count.
#[test]
fn a_planted_upward_import_fails() {
    let doc = std::fs::read_to_string(repo().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let table = layer_table(&doc);
    let planted = vec![
        (
            "core/world.rs".to_string(),
            "use crate::msg::Message;\n    model: Option<crate::learn::dqn::Model>,\n".to_string(),
        ),
        (
            "msg.rs".to_string(),
            "use crate::core::vehicle::Command;\n".to_string(),
        ),
        (
            "config/mod.rs".to_string(),
            "/// See [`crate::core::payoff`].\n// crate::cli is not used here\n".to_string(),
        ),
    ];
    let bad = violations(&table, &edges(&planted));
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(
        bad[0].starts_with("src/core/world.rs:2: core uses learn"),
        "{bad:?}"
    );
    assert!(bad[1].starts_with("src/msg.rs:1: msg uses core"), "{bad:?}");
}
