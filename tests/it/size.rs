//! The size limits of ARCHITECTURE.md, checked against the code: no file of `src/` over 500
//! lines and no function over 80, tests left out (a `tests.rs` file, a `#[cfg(test)]` module),
//! except the items the table "Size limits" names with a reason. An exception that is no
//! longer over its limit fails too, so the table stays true.

use std::collections::BTreeSet;

use crate::repo;

const FILE_LIMIT: usize = 500;
const FN_LIMIT: usize = 80;

/// The text of a source file with every comment, string and char literal blanked out (the
/// line structure kept), so braces and `fn` are read from code only.
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |c: char| if c == '\n' { '\n' } else { ' ' };
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == '/' && b.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if b[i] == '*' && b.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
        } else if c == 'r'
            && (next == Some('"') || next == Some('#'))
            && !ident(b.get(i.wrapping_sub(1)))
        {
            // A raw string r"..." or r#"..."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let mut k = j + 1;
            while k < b.len() {
                let closes = b[k] == '"' && (1..=hashes).all(|h| b.get(k + h) == Some(&'#'));
                k += 1;
                if closes {
                    k += hashes;
                    break;
                }
            }
            let k = k.min(b.len());
            for ch in &b[i..k] {
                out.push(blank(*ch));
            }
            i = k;
        } else if c == '"' {
            out.push(' ');
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    out.push(' ');
                    i += 1;
                }
                if i < b.len() {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
            out.push(' ');
            i += 1;
        } else if c == '\'' && (b.get(i + 2) == Some(&'\'') || next == Some('\\')) {
            // A char literal ('{', '\n', '\''); a lifetime ('a) has no closing quote.
            let mut j = i + 1;
            if b.get(j) == Some(&'\\') {
                j += 1;
            }
            j += 1;
            while j < b.len() && b[j] != '\'' {
                j += 1;
            }
            for _ in i..=j.min(b.len() - 1) {
                out.push(' ');
            }
            i = j + 1;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn ident(c: Option<&char>) -> bool {
    c.is_some_and(|c| c.is_ascii_alphanumeric() || *c == '_')
}

/// The line range (0-based, inclusive) of the inline `#[cfg(test)]` module, if any.
fn test_module(code: &[&str]) -> Option<(usize, usize)> {
    let start = (0..code.len()).find(|&k| {
        code[k].trim() == "#[cfg(test)]"
            && code
                .get(k + 1)
                .is_some_and(|l| l.trim_start().starts_with("mod ") && l.trim_end().ends_with('{'))
    })?;
    Some((start, block_end(code, start + 1)))
}

/// The line where the block opened on line `open` (its first `{`) closes.
fn block_end(code: &[&str], open: usize) -> usize {
    let mut depth = 0i64;
    let mut seen = false;
    for (k, line) in code.iter().enumerate().skip(open) {
        for ch in line.chars() {
            match ch {
                '{' => {
                    depth += 1;
                    seen = true;
                }
                '}' => depth -= 1,
                _ => {}
            }
        }
        if seen && depth <= 0 {
            return k;
        }
        if !seen && line.trim_end().ends_with(';') {
            return k; // a declaration without a body
        }
    }
    code.len() - 1
}

/// The name of the function a line declares, if it does.
fn fn_name(line: &str) -> Option<String> {
    // A visibility first: `pub`, `pub(crate)`, `pub(in some::path)`.
    let mut rest = line.trim_start();
    if rest.starts_with("pub(") {
        rest = rest.split_once(')').map_or("", |(_, r)| r);
    } else if let Some(r) = rest.strip_prefix("pub ") {
        rest = r;
    }
    let words: Vec<&str> = rest.split_whitespace().collect();
    let k = words.iter().position(|w| *w == "fn")?;
    let before_ok = words[..k].iter().all(|w| {
        matches!(
            *w,
            "const" | "async" | "unsafe" | "extern" | "\"C\"" | "default"
        )
    });
    if !before_ok {
        return None;
    }
    let name: String = words
        .get(k + 1)?
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
        .collect();
    (!name.is_empty()).then_some(name)
}

/// Over-limit items of one file (path under `src/`): `("file", lines)` and `(fn name, lines)`.
fn oversized(rel: &str, text: &str) -> Vec<(String, usize)> {
    if rel.ends_with("/tests.rs") {
        return Vec::new();
    }
    let code = code_only(text);
    let lines: Vec<&str> = code.lines().collect();
    let tests = test_module(&lines);
    let in_tests = |k: usize| tests.is_some_and(|(a, b)| (a..=b).contains(&k));
    let mut out = Vec::new();
    let counted = lines.len() - tests.map_or(0, |(a, b)| b - a + 1);
    if counted > FILE_LIMIT {
        out.push(("file".to_string(), counted));
    }
    for k in 0..lines.len() {
        if in_tests(k) {
            continue;
        }
        if let Some(name) = fn_name(lines[k]) {
            let end = block_end(&lines, k);
            let n = end - k + 1;
            if n > FN_LIMIT {
                out.push((name, n));
            }
        }
    }
    out
}

/// The exceptions table of ARCHITECTURE.md: (path under `src/`, item).
fn exceptions(doc: &str) -> BTreeSet<(String, String)> {
    let section = doc
        .split("\n## Size limits\n")
        .nth(1)
        .expect("ARCHITECTURE.md has a section \"Size limits\"");
    let section = section.split("\n## ").next().unwrap_or(section);
    section
        .lines()
        .filter(|l| l.starts_with("| `src/"))
        .map(|l| {
            let cells: Vec<&str> = l.trim_matches('|').split('|').collect();
            let unquote = |c: &str| c.trim().trim_matches('`').to_string();
            let path = unquote(cells[0]).trim_start_matches("src/").to_string();
            (path, unquote(cells.get(1).copied().unwrap_or("file")))
        })
        .collect()
}

#[test]
fn files_and_functions_keep_their_limits_or_are_named_exceptions() {
    let doc = std::fs::read_to_string(repo().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let allowed = exceptions(&doc);
    let files = crate::source_files();
    let mut found = BTreeSet::new();
    let mut bad = Vec::new();
    for (rel, text) in &files {
        for (item, n) in oversized(rel, text) {
            let key = (rel.clone(), item.clone());
            if !allowed.contains(&key) {
                bad.push(format!("src/{rel}: {item} has {n} lines"));
            }
            found.insert(key);
        }
    }
    let stale: Vec<String> = allowed
        .difference(&found)
        .map(|(p, i)| format!("src/{p}: {i} is within its limit; drop it from the table"))
        .collect();
    assert!(
        bad.is_empty() && stale.is_empty(),
        "size limits (file {FILE_LIMIT}, fn {FN_LIMIT} lines; see ARCHITECTURE.md):\n{}",
        bad.iter()
            .chain(&stale)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// The checker itself: a planted long function and a long file are found, while braces in
/// strings, chars and comments, and a test module, are not counted.
#[test]
fn the_size_checker_finds_a_planted_long_function() {
    let mut text =
        String::from("pub(in crate::x) fn long() {\n    let s = \"}}}\"; // }\n    let c = '}';\n");
    text.push_str(&"    work();\n".repeat(FN_LIMIT));
    text.push_str("}\n\nfn short<'a>(x: &'a str) -> &'a str {\n    x\n}\n");
    let found = oversized("planted.rs", &text);
    assert_eq!(found, vec![("long".to_string(), FN_LIMIT + 4)]);
    let file = "const X: u8 = 0;\n".repeat(FILE_LIMIT + 1);
    assert_eq!(
        oversized("big.rs", &file),
        vec![("file".to_string(), FILE_LIMIT + 1)]
    );
    let mut file = "const X: u8 = 0;\n".repeat(FILE_LIMIT - 10);
    file.push_str("#[cfg(test)]\nmod tests {\n");
    file.push_str(&"    fn t() {}\n".repeat(2 * FILE_LIMIT));
    file.push_str("}\n");
    assert_eq!(
        oversized("tested.rs", &file),
        Vec::new(),
        "a test module is not counted"
    );
}
