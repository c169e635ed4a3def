//! The workspace's architecture, checked: no crate depends on one above it
//! (the layers ARCHITECTURE.md names), every member of the workspace has a
//! layer, and within each of the seeker's crates no two modules reach each
//! other through `crate::` or `super::` paths, so a reader can take the
//! modules in an order where each needs only those before it. The crates'
//! dependencies come from `cargo metadata` (every table a manifest can
//! spell, target tables included), and each file is read whole but for its
//! comments, string literals and `#[cfg(test)]` items. sim-core's own
//! modules are left out: its powertrains and controllers call each other by
//! design (a series step asks its controller, which asks the step table),
//! and the simulator is read as one.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use seeker_deploy_tests::repo_root;

/// Each workspace crate (by its package name) and the workspace crates it
/// may depend on outside its tests: what is below it.
const LAYERS: &[(&str, &[&str])] = &[
    ("sim-core", &[]),
    ("seeker-filter", &[]),
    ("seeker-search", &[]),
    ("seeker-proto", &[]),
    (
        "seeker-model",
        &["sim-core", "seeker-filter", "seeker-search", "seeker-proto"],
    ),
    ("seeker-store", &["seeker-model"]),
    (
        "seeker-coordinator",
        &["seeker-model", "seeker-proto", "seeker-store"],
    ),
    ("seeker-client", &["seeker-model", "seeker-proto"]),
    (
        "seeker-viewer",
        &[
            "seeker-model",
            "seeker-proto",
            "seeker-store",
            "seeker-client",
        ],
    ),
    ("worker", &["seeker-client", "seeker-model", "seeker-proto"]),
    (
        "seeker",
        &[
            "sim-core",
            "seeker-filter",
            "seeker-search",
            "seeker-proto",
            "seeker-model",
            "seeker-store",
            "seeker-coordinator",
            "seeker-client",
            "seeker-viewer",
        ],
    ),
    // The structural and recipe tests sit above everything they check.
    ("seeker-deploy-tests", &["seeker-model"]),
];

/// One workspace member as `cargo metadata` describes it.
struct Member {
    name: String,
    dir: PathBuf,
    /// The workspace crates it needs to be built (normal and build
    /// dependencies, any target), not those only its tests use.
    needs: BTreeSet<String>,
}

fn members() -> Vec<Member> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let out = std::process::Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(repo_root())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = meta["packages"].as_array().unwrap();
    let names: BTreeSet<&str> = packages
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    packages
        .iter()
        .map(|p| Member {
            name: p["name"].as_str().unwrap().to_string(),
            dir: Path::new(p["manifest_path"].as_str().unwrap())
                .parent()
                .unwrap()
                .to_path_buf(),
            needs: p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].as_str() != Some("dev"))
                .map(|d| d["name"].as_str().unwrap())
                .filter(|d| names.contains(d))
                .map(str::to_string)
                .collect(),
        })
        .collect()
}

#[test]
fn no_crate_depends_on_one_above_it() {
    let members = members();
    assert_eq!(
        members.len(),
        LAYERS.len(),
        "every workspace member needs a layer here, and every layer a member: {:?}",
        members.iter().map(|m| &m.name).collect::<Vec<_>>()
    );
    for m in &members {
        let Some((_, allowed)) = LAYERS.iter().find(|(n, _)| *n == m.name) else {
            panic!("{} is a workspace member without a layer in LAYERS", m.name);
        };
        let above: Vec<&String> = m
            .needs
            .iter()
            .filter(|d| !allowed.contains(&d.as_str()))
            .collect();
        assert!(
            above.is_empty(),
            "{} depends on {above:?}, which its layer may not",
            m.name
        );
    }
    // The check reads what it is about: the model does name its layer.
    let model = members.iter().find(|m| m.name == "seeker-model").unwrap();
    assert!(model.needs.contains("sim-core"), "{:?}", model.needs);
}

/// A token of Rust source, with comments and literals gone.
#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Punct(char),
}

/// The identifiers and punctuation of Rust source: comments (nested block
/// comments too), string, raw-string, byte and char literals dropped, so
/// that a brace or a path inside them is not taken for code.
fn tokens(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let mut out = vec![];
    let mut i = 0;
    let at = |i: usize| c.get(i).copied().unwrap_or('\0');
    while i < c.len() {
        let ch = c[i];
        if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if ch == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                i += if c[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
        } else if (ch == 'r' || (ch == 'b' && at(i + 1) == 'r'))
            && matches!(at(i + 1 + usize::from(ch == 'b')), '"' | '#')
            && (i == 0 || !(c[i - 1].is_alphanumeric() || c[i - 1] == '_'))
        {
            // A raw string: r"…", r#"…"#, br"…".
            let mut j = i + 1 + usize::from(ch == 'b');
            let mut hashes = 0;
            while at(j) == '#' {
                hashes += 1;
                j += 1;
            }
            if at(j) != '"' {
                // `r#ident`, a raw identifier.
                out.push(Tok::Ident(
                    c[i + 2..]
                        .iter()
                        .take_while(|x| x.is_alphanumeric() || **x == '_')
                        .collect(),
                ));
                i = j;
                while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                    i += 1;
                }
                continue;
            }
            j += 1;
            loop {
                if j >= c.len() {
                    break;
                }
                if c[j] == '"' && (1..=hashes).all(|k| at(j + k) == '#') {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            i = j;
        } else if ch == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            if at(i + 1) == '\\' {
                i += 2;
                while i < c.len() && c[i] != '\'' {
                    i += 1;
                }
                i += 1;
            } else if at(i + 2) == '\'' {
                i += 3;
            } else {
                i += 1;
            }
        } else if ch.is_alphabetic() || ch == '_' {
            let start = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            // b"…" and b'…' are literals, not the identifier `b`.
            if word == "b" && matches!(at(i), '"' | '\'') {
                continue;
            }
            out.push(Tok::Ident(word));
        } else {
            if !ch.is_whitespace() {
                out.push(Tok::Punct(ch));
            }
            i += 1;
        }
    }
    out
}

fn is_punct(t: Option<&Tok>, p: char) -> bool {
    t == Some(&Tok::Punct(p))
}

/// The tokens without the items marked `#[cfg(test)]`: what the module
/// needs to be built, not what its tests use.
fn without_test_items(toks: &[Tok]) -> Vec<Tok> {
    let is_cfg_test = |i: usize| {
        let want = [
            Tok::Punct('#'),
            Tok::Punct('['),
            Tok::Ident("cfg".into()),
            Tok::Punct('('),
            Tok::Ident("test".into()),
            Tok::Punct(')'),
            Tok::Punct(']'),
        ];
        toks.get(i..i + want.len()) == Some(&want[..])
    };
    let mut out = vec![];
    let mut i = 0;
    while i < toks.len() {
        if !is_cfg_test(i) {
            out.push(toks[i].clone());
            i += 1;
            continue;
        }
        // Skip the item: up to its `;` at depth 0, or its first brace
        // group and what closes it.
        i += 7;
        let mut depth = 0usize;
        while i < toks.len() {
            match &toks[i] {
                Tok::Punct('{') | Tok::Punct('(') | Tok::Punct('[') => depth += 1,
                Tok::Punct('}') | Tok::Punct(')') | Tok::Punct(']') => {
                    depth = depth.saturating_sub(1);
                    if depth == 0 && toks[i] == Tok::Punct('}') {
                        i += 1;
                        break;
                    }
                }
                Tok::Punct(';') if depth == 0 => {
                    i += 1;
                    break;
                }
                _ => {}
            }
            i += 1;
        }
    }
    out
}

/// The names a path names at its first segment after `at`: `NAME`, or each
/// first segment of a group `{A::x, B}`.
fn first_segments(toks: &[Tok], at: usize) -> Vec<String> {
    match toks.get(at) {
        Some(Tok::Ident(n)) => vec![n.clone()],
        Some(Tok::Punct('{')) => {
            let mut names = vec![];
            let mut depth = 0;
            let mut expect = true;
            for t in &toks[at..] {
                match t {
                    Tok::Punct('{') => {
                        depth += 1;
                        expect = depth == 1;
                    }
                    Tok::Punct('}') => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    Tok::Punct(',') if depth == 1 => expect = true,
                    Tok::Ident(n) if expect && depth == 1 => {
                        names.push(n.clone());
                        expect = false;
                    }
                    _ => {
                        if depth == 1 {
                            expect = false;
                        }
                    }
                }
            }
            names
        }
        _ => vec![],
    }
}

/// The top-level modules of its crate that a file's code names, given the
/// file's module path (`["run", "plan"]` for `src/run/plan.rs`), through
/// `crate::` paths and `super::` paths that climb to the crate root.
fn named_modules(src: &str, module: &[String]) -> BTreeSet<String> {
    let toks = without_test_items(&tokens(src));
    let mut out = BTreeSet::new();
    // The inline modules (`mod x { … }`) open at each point, with the
    // depth their brace opened at: `super::` inside one climbs from it.
    let mut inline: Vec<(String, usize)> = vec![];
    let mut depth = 0usize;
    let sep = |i: usize| is_punct(toks.get(i), ':') && is_punct(toks.get(i + 1), ':');
    let mut i = 0;
    while i < toks.len() {
        match &toks[i] {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                depth = depth.saturating_sub(1);
                if inline.last().is_some_and(|(_, d)| *d == depth) {
                    inline.pop();
                }
            }
            Tok::Ident(k) if k == "mod" => {
                if let (Some(Tok::Ident(name)), true) =
                    (toks.get(i + 1), is_punct(toks.get(i + 2), '{'))
                {
                    inline.push((name.clone(), depth));
                }
            }
            Tok::Ident(k) if k == "crate" && sep(i + 1) => {
                out.extend(first_segments(&toks, i + 3));
            }
            Tok::Ident(k) if k == "super" && (i == 0 || !sep(i.saturating_sub(2))) => {
                let mut path: Vec<String> = module.to_vec();
                path.extend(inline.iter().map(|(n, _)| n.clone()));
                let mut j = i;
                while matches!(toks.get(j), Some(Tok::Ident(k)) if k == "super") && sep(j + 1) {
                    path.pop();
                    j += 3;
                }
                match path.first() {
                    // Climbed to the root: the next segment is a top-level
                    // module (or an item of lib.rs, which the caller drops).
                    None => out.extend(first_segments(&toks, j)),
                    Some(top) => {
                        out.insert(top.clone());
                    }
                }
                // A `pub(super)` has no path: step over the keyword.
                i = j.max(i + 1);
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    out
}

/// The modules of the crate whose sources are in `src`: each top-level
/// module and the other top-level modules its code names.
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
        let rel = file.strip_prefix(src).unwrap().with_extension("");
        let mut module: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().to_string())
            .collect();
        if module.last().is_some_and(|m| m == "mod") {
            module.pop();
        }
        let top = module[0].clone();
        if top == "lib" || top == "main" {
            continue;
        }
        let names = named_modules(&std::fs::read_to_string(&file).unwrap(), &module);
        let deps = graph.entry(top.clone()).or_default();
        deps.extend(names.into_iter().filter(|n| *n != top));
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
    let mut edges = 0;
    for m in members() {
        if m.name == "sim-core" {
            continue;
        }
        let graph = module_graph(&m.dir.join("src"));
        edges += graph.values().map(BTreeSet::len).sum::<usize>();
        if let Some(cycle) = a_cycle(&graph) {
            panic!(
                "{}: the modules {} reach each other",
                m.name,
                cycle.join(" -> ")
            );
        }
    }
    // The check reads what it is about: the crates' modules do use each
    // other.
    assert!(edges > 50, "only {edges} edges between modules were found");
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
    // And the graph reads `crate::` and `super::` paths, grouped ones
    // included, code after a test module too, and nothing in comments,
    // strings or test items.
    let dir = std::env::temp_dir().join(format!("seeker-layout-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("src/v")).unwrap();
    std::fs::write(dir.join("src/x.rs"), "use crate::{y::A, z};\n// crate::w\n").unwrap();
    std::fs::write(
        dir.join("src/y.rs"),
        "fn f() { crate::x::g() }\n#[cfg(test)]\nuse crate::w;\n\
         #[cfg(test)]\nmod tests { use crate::w; fn g() { let _ = '{'; } }\n\
         fn h() -> &'static str { \"crate::w {\" }\n\
         fn k() { super::u::f() }\n",
    )
    .unwrap();
    std::fs::write(dir.join("src/z.rs"), "").unwrap();
    std::fs::write(dir.join("src/w.rs"), "").unwrap();
    std::fs::write(dir.join("src/u.rs"), "mod inner { use super::super::t; }\n").unwrap();
    std::fs::write(dir.join("src/t.rs"), "").unwrap();
    std::fs::write(dir.join("src/v/mod.rs"), "use super::s::X;\n").unwrap();
    std::fs::write(
        dir.join("src/v/a.rs"),
        "use super::b;\nuse super::super::w;\n",
    )
    .unwrap();
    std::fs::write(dir.join("src/s.rs"), "").unwrap();
    let g = module_graph(&dir.join("src"));
    std::fs::remove_dir_all(&dir).unwrap();
    let set = |names: &[&str]| names.iter().map(|n| n.to_string()).collect::<BTreeSet<_>>();
    assert_eq!(g["x"], set(&["y", "z"]));
    assert_eq!(g["y"], set(&["x", "u"]));
    assert_eq!(g["u"], set(&["t"]));
    assert_eq!(g["v"], set(&["s", "w"]));
    assert!(a_cycle(&g).is_some());
}
