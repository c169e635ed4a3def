//! The workspace's architecture, checked: no crate depends on one above it
//! (the layers ARCHITECTURE.md names), and within each of the seeker's
//! crates no two modules reach each other through `crate::` paths, so a
//! reader can take the modules in an order where each needs only those
//! before it. sim-core's own modules are left out: its powertrains and
//! controllers call each other by design (a series step asks its
//! controller, which asks the step table), and the simulator is read as one.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use seeker_deploy_tests::repo_root;

/// Each workspace crate (by its folder) and the workspace crates it may
/// depend on: what is below it.
const LAYERS: &[(&str, &[&str])] = &[
    ("sim-core", &[]),
    ("seeker/filter", &[]),
    ("seeker/search", &[]),
    ("proto", &[]),
    (
        "seeker/model",
        &["sim-core", "seeker-filter", "seeker-search", "seeker-proto"],
    ),
    ("seeker/store", &["seeker-model"]),
    (
        "seeker/coordinator",
        &["seeker-model", "seeker-proto", "seeker-store"],
    ),
    ("seeker/client", &["seeker-model", "seeker-proto"]),
    (
        "seeker/viewer",
        &[
            "seeker-model",
            "seeker-proto",
            "seeker-store",
            "seeker-client",
        ],
    ),
    ("worker", &["seeker-client", "seeker-model", "seeker-proto"]),
];

/// The workspace crates a manifest's `[dependencies]` names.
fn workspace_dependencies(manifest: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut in_deps = false;
    for line in manifest.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_deps = line == "[dependencies]";
            continue;
        }
        if !in_deps {
            continue;
        }
        let name = line.split(['=', '.', ' ']).next().unwrap_or("");
        if name == "sim-core" || name.starts_with("seeker") {
            out.insert(name.to_string());
        }
    }
    out
}

#[test]
fn no_crate_depends_on_one_above_it() {
    let root = repo_root();
    for (dir, allowed) in LAYERS {
        let manifest = std::fs::read_to_string(root.join(dir).join("Cargo.toml")).unwrap();
        let deps = workspace_dependencies(&manifest);
        let above: Vec<&String> = deps
            .iter()
            .filter(|d| !allowed.contains(&d.as_str()))
            .collect();
        assert!(
            above.is_empty(),
            "{dir} depends on {above:?}, which its layer may not"
        );
    }
    // The check reads what it is about: the model does name its layer.
    let model = std::fs::read_to_string(root.join("seeker/model/Cargo.toml")).unwrap();
    assert!(workspace_dependencies(&model).contains("sim-core"));
}

/// Code without comments and without its test module: what the module
/// needs to be built, not what its documentation links or its tests use.
fn code_of(text: &str) -> String {
    let body = match text.find("#[cfg(test)]") {
        Some(i) => &text[..i],
        None => text,
    };
    body.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The modules of the crate whose sources are in `src`: each top-level
/// module and the other top-level modules its code names as `crate::NAME`.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut files = vec![];
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    for file in files {
        let rel = file.strip_prefix(src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" || top == "main" {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(&file).unwrap());
        let deps = graph.entry(top.clone()).or_default();
        let mut rest = code.as_str();
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let names: Vec<&str> = if let Some(group) = rest.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                group[..end]
                    .split(',')
                    .map(|item| item.trim().split("::").next().unwrap_or(""))
                    .collect()
            } else {
                vec![
                    rest.split(|c: char| !(c.is_alphanumeric() || c == '_'))
                        .next()
                        .unwrap_or(""),
                ]
            };
            for name in names {
                if !name.is_empty()
                    && name != top
                    && name
                        .chars()
                        .all(|c| c.is_lowercase() || c == '_' || c.is_ascii_digit())
                {
                    deps.insert(name.to_string());
                }
            }
        }
    }
    // Only edges between modules of this crate count.
    let modules: BTreeSet<String> = graph.keys().cloned().collect();
    for deps in graph.values_mut() {
        deps.retain(|d| modules.contains(d));
    }
    graph
}

/// A cycle of the graph, if it has one, as the modules along it.
fn a_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        done: &mut BTreeSet<String>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == node) {
            let mut cycle = path[at..].to_vec();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, done, path) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|n| visit(n, graph, &mut done, &mut Vec::new()))
}

#[test]
fn the_seeker_crates_modules_form_no_cycle() {
    let root = repo_root();
    for dir in [
        "proto",
        "seeker",
        "seeker/filter",
        "seeker/search",
        "seeker/model",
        "seeker/store",
        "seeker/coordinator",
        "seeker/client",
        "seeker/viewer",
    ] {
        let graph = module_graph(&root.join(dir).join("src"));
        assert!(
            graph.len() > 1 || dir == "seeker/filter",
            "{dir}: {graph:?}"
        );
        if let Some(cycle) = a_cycle(&graph) {
            panic!("{dir}: the modules {} reach each other", cycle.join(" -> "));
        }
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    // The finder must see a cycle where there is one, or the test above
    // proves nothing.
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.entry("a".into()).or_default().insert("b".into());
    g.entry("b".into()).or_default().insert("c".into());
    g.entry("c".into()).or_default().insert("a".into());
    g.entry("d".into()).or_default();
    assert_eq!(
        a_cycle(&g),
        Some(vec!["a".into(), "b".into(), "c".into(), "a".into()])
    );
    g.get_mut("c").unwrap().clear();
    assert_eq!(a_cycle(&g), None);
    // And the graph reads `crate::` paths, grouped ones included, and
    // nothing in comments or tests.
    let dir = std::env::temp_dir().join(format!("seeker-layout-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("src")).unwrap();
    std::fs::write(dir.join("src/x.rs"), "use crate::{y::A, z};\n// crate::w\n").unwrap();
    std::fs::write(
        dir.join("src/y.rs"),
        "fn f() { crate::x::g() }\n#[cfg(test)]\nuse crate::w;\n",
    )
    .unwrap();
    std::fs::write(dir.join("src/z.rs"), "").unwrap();
    std::fs::write(dir.join("src/w.rs"), "").unwrap();
    let g = module_graph(&dir.join("src"));
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(g["x"], BTreeSet::from(["y".to_string(), "z".to_string()]));
    assert_eq!(g["y"], BTreeSet::from(["x".to_string()]));
    assert!(a_cycle(&g).is_some());
}
