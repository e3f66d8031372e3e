//! The modules of `src/gpu` depend on each other without a cycle: each
//! file's paths through `super::` (or `crate::gpu::`), and in `mod.rs` its
//! paths into the child modules, make the edges of a graph that must be a DAG.
//! An item of `mod.rs` (its own or one it re-exports) counts as the `mod`
//! module, so a child that uses `super::Gpu` depends on `mod` and everything
//! `mod` uses.

use std::collections::{BTreeMap, BTreeSet};

/// Every file of `src/gpu`, by module name (`mod` for `mod.rs`).
const SOURCES: &[(&str, &str)] = &[
    ("bricked", include_str!("bricked.rs")),
    ("commands", include_str!("commands.rs")),
    ("context", include_str!("context.rs")),
    ("frame", include_str!("frame.rs")),
    ("host_pages", include_str!("host_pages.rs")),
    ("interface_tests", include_str!("interface_tests.rs")),
    ("kernel", include_str!("kernel.rs")),
    ("mod", include_str!("mod.rs")),
    ("module_graph", include_str!("module_graph.rs")),
    ("options", include_str!("options.rs")),
    ("pipeline", include_str!("pipeline.rs")),
    ("quads", include_str!("quads.rs")),
    ("raycast", include_str!("raycast.rs")),
    ("resources", include_str!("resources.rs")),
    ("tests", include_str!("tests.rs")),
];

#[derive(Debug, Clone, PartialEq)]
enum Token<'a> {
    Ident(&'a str),
    /// `::`
    Path,
    /// Any other punctuation character.
    Punct(char),
}

/// The source's identifiers and punctuation, without comments, string and
/// character literals (whose text is not code).
fn tokens(src: &str) -> Vec<Token<'_>> {
    let bytes = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let rest = &src[i..];
        if rest.starts_with("//") {
            i += rest.find('\n').unwrap_or(rest.len());
        } else if rest.starts_with("/*") {
            // Nested block comments.
            let (mut depth, mut j) = (0, i);
            while j < bytes.len() {
                if bytes[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if bytes[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    j += 1;
                }
            }
            i = j;
        } else if let Some(len) = raw_string(rest) {
            i += len;
        } else if c == b'"' || (c == b'b' && rest[1..].starts_with('"')) {
            let mut j = i + if c == b'b' { 2 } else { 1 };
            while j < bytes.len() && bytes[j] != b'"' {
                j += if bytes[j] == b'\\' { 2 } else { 1 };
            }
            i = j + 1;
        } else if c == b'\'' {
            // A character literal ('x', '\n', '{') or a lifetime ('a).
            let close = if rest[1..].starts_with('\\') {
                rest.get(3..).and_then(|r| r.find('\'')).map(|n| n + 3)
            } else {
                rest[1..]
                    .char_indices()
                    .nth(1)
                    .filter(|&(_, ch)| ch == '\'')
                    .map(|(n, _)| n + 1)
            };
            i += close.map_or(1, |n| n + 1);
        } else if c == b'_' || c.is_ascii_alphabetic() {
            let len = rest
                .find(|ch: char| !(ch == '_' || ch.is_ascii_alphanumeric()))
                .unwrap_or(rest.len());
            out.push(Token::Ident(&rest[..len]));
            i += len;
        } else if rest.starts_with("::") {
            out.push(Token::Path);
            i += 2;
        } else {
            let ch = rest.chars().next().unwrap_or(' ');
            if !ch.is_whitespace() {
                out.push(Token::Punct(ch));
            }
            i += ch.len_utf8();
        }
    }
    out
}

/// The length of a raw string literal (`r"..."`, `br#"..."#`) at the start of `s`.
fn raw_string(s: &str) -> Option<usize> {
    let body = s.strip_prefix("br").or_else(|| s.strip_prefix('r'))?;
    let hashes = body.len() - body.trim_start_matches('#').len();
    let open = &body[hashes..];
    if !open.starts_with('"') {
        return None;
    }
    let close = format!("\"{}", "#".repeat(hashes));
    let end = open[1..].find(&close)?;
    Some(s.len() - open.len() + 1 + end + close.len())
}

/// Drops the contents of inline `mod name { ... }` blocks (a nested test
/// module's `super` is the file's own module).
fn without_nested_modules(tokens: Vec<Token<'_>>) -> Vec<Token<'_>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < tokens.len() {
        if let [Token::Ident("mod"), Token::Ident(_), Token::Punct('{'), ..] = &tokens[i..] {
            let mut depth = 0;
            for (j, t) in tokens.iter().enumerate().skip(i + 2) {
                match t {
                    Token::Punct('{') => depth += 1,
                    Token::Punct('}') => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    i = j + 1;
                    break;
                }
            }
            if depth != 0 {
                i = tokens.len();
            }
        } else {
            out.push(tokens[i].clone());
            i += 1;
        }
    }
    out
}

/// The first segment of each path of the use tree (or path) at `tokens`:
/// `a::B` gives `a`, `{a::B, C}` gives `a` and `C`, `*` and `self` give `self`.
fn first_segments<'a>(tokens: &[Token<'a>]) -> Vec<&'a str> {
    match tokens.first() {
        Some(Token::Ident(name)) => vec![*name],
        Some(Token::Punct('*')) => vec!["self"],
        Some(Token::Punct('{')) => {
            let mut found = Vec::new();
            let (mut depth, mut at_start) = (0, true);
            for t in tokens {
                match t {
                    Token::Punct('{') => depth += 1,
                    Token::Punct('}') => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    Token::Punct(',') if depth == 1 => at_start = true,
                    _ if depth == 1 && at_start => {
                        at_start = false;
                        found.extend(first_segments(std::slice::from_ref(t)));
                    }
                    _ => {}
                }
            }
            found
        }
        _ => Vec::new(),
    }
}

/// The modules `module` (whose source is `src`) depends on, of `modules`.
fn dependencies(module: &str, src: &str, modules: &BTreeSet<&str>) -> BTreeSet<String> {
    let tokens = without_nested_modules(tokens(src));
    let mut found = BTreeSet::new();
    let mut add = |name: &str| {
        let target = match name {
            "self" | "super" => "mod",
            n if modules.contains(n) => n,
            _ => "mod", // an item of mod.rs
        };
        if target != module {
            found.insert(target.to_string());
        }
    };
    for i in 0..tokens.len() {
        let after = |n: usize| &tokens[(i + n).min(tokens.len())..];
        let preceded_by_path = i > 0 && tokens[i - 1] == Token::Path;
        match &tokens[i..] {
            // The parent: in mod.rs `super` is the crate root, not a module here.
            [Token::Ident("super"), Token::Path, ..] if module != "mod" && !preceded_by_path => {
                first_segments(after(2)).into_iter().for_each(&mut add)
            }
            [Token::Ident("crate"), Token::Path, Token::Ident("gpu"), Token::Path, ..] => {
                first_segments(after(4)).into_iter().for_each(&mut add)
            }
            [Token::Ident("crate"), Token::Path, Token::Ident("gpu"), ..] => add("self"),
            // A path into a module by its name (in mod.rs, or one a child imported).
            [Token::Ident(name), Token::Path, ..] if modules.contains(name) => {
                let through_self = i > 1 && tokens[i - 2] == Token::Ident("self");
                if !preceded_by_path || through_self {
                    add(name);
                }
            }
            // `use a::{b::C}` in mod.rs, `pub use a::B`: `a` followed by a tree.
            _ => {}
        }
    }
    found
}

type Graph = BTreeMap<String, BTreeSet<String>>;

fn graph(sources: &[(&str, &str)]) -> Graph {
    let modules: BTreeSet<&str> = sources.iter().map(|&(name, _)| name).collect();
    sources
        .iter()
        .map(|&(name, src)| (name.to_string(), dependencies(name, src, &modules)))
        .collect()
}

/// A cycle of the graph, as the modules along it (the first repeated at the
/// end), if there is one.
fn cycle(graph: &Graph) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &Graph,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|n| n == node) {
            let mut cycle = path[at..].to_vec();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, graph, path, done) {
                return Some(cycle);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|node| visit(node, graph, &mut Vec::new(), &mut done))
}

#[test]
fn the_gpu_modules_form_a_dag() {
    let graph = graph(SOURCES);
    if let Some(cycle) = cycle(&graph) {
        panic!(
            "src/gpu has an import cycle: {}\n{graph:#?}",
            cycle.join(" -> ")
        );
    }
    // The parser sees the edges there are (a graph without edges has no cycle).
    let edges = [
        ("mod", "frame"),
        ("mod", "kernel"),
        ("frame", "commands"),
        ("frame", "resources"),
        ("resources", "commands"),
        ("kernel", "commands"),
        ("context", "options"),
        ("raycast", "mod"),
        ("tests", "mod"),
    ];
    for (from, to) in edges {
        assert!(
            graph[from].contains(to),
            "no edge {from} -> {to}: {graph:#?}"
        );
    }
}

/// Every file of src/gpu is in `SOURCES`, so a new module cannot escape the check.
#[test]
fn every_gpu_file_is_checked() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/src/gpu");
    let on_disk: BTreeSet<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter_map(|name| name.strip_suffix(".rs").map(str::to_string))
        .collect();
    let listed: BTreeSet<String> = SOURCES.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(on_disk, listed);
}

#[test]
fn the_check_finds_cycles() {
    // Each way of reaching the parent or a sibling closes a cycle through `mod`.
    let children = [
        "use super::Gpu;\n",
        "use super::{\n    b::Thing,\n    Gpu,\n};\n",
        "use super::*;\n",
        "fn f() -> crate::gpu::Gpu { todo!() }\n",
        "fn f() { super::Gpu::new(); }\n",
    ];
    for a in children {
        let sources = [
            ("mod", "use a::Item;\nuse b::Other;\n"),
            ("a", a),
            ("b", ""),
        ];
        let found = cycle(&graph(&sources));
        assert!(found.is_some(), "no cycle found with a = {a:?}");
    }
    // Sibling to sibling and back, through a nested use tree.
    let sources = [
        ("mod", "mod a;\nmod b;\n"),
        ("a", "use super::{b::{self, X}};\n"),
        ("b", "use super::a::Y;\n"),
    ];
    assert_eq!(
        cycle(&graph(&sources)),
        Some(vec!["a".into(), "b".into(), "a".into()])
    );
    // What is not a dependency: comments, strings, a nested module's
    // `super`, declarations of child modules, a child's own name.
    let sources = [
        ("mod", "mod a;\npub mod b;\n// b::Gpu\n"),
        (
            "a",
            "// use super::Gpu;\nconst S: &str = \"super::Gpu\";\nconst R: &str = r#\"super::X\"#;\n\
             fn f<'a>(c: char) -> bool { c == '{' }\n\
             #[cfg(test)]\nmod tests {\n    use super::*;\n}\n",
        ),
        ("b", "use super::a::Z;\n"),
    ];
    let graph = graph(&sources);
    assert_eq!(cycle(&graph), None, "{graph:#?}");
    assert!(graph["a"].is_empty(), "{graph:#?}");
    assert!(graph["mod"].is_empty(), "{graph:#?}");
}
