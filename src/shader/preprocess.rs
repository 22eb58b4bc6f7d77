//! A small WGSL preprocessor, in the spirit of vello's: shared snippets, flags and unrolling.
//!
//! Directives (each on a line of its own):
//! - `#import name` inserts the snippet `shaders/shared/name.wgsl` (once per module);
//! - `#ifdef NAME`, `#ifndef NAME`, `#else`, `#endif` keep or drop lines by define;
//! - `#for I in A..B` … `#endfor` repeats the lines between, with `${I}` replaced by each value;
//!   `A` and `B` are integers or valued defines; loops nest.
//!
//! Anywhere in a line, `${NAME}` is replaced by the value of a valued define or loop variable,
//! and `${A+B}` by the sum of such values or integers (a sliding window's `${I+X}`), each term
//! a value or a product of values (`${4*Q+1}`: component 1 of quad Q).
//! Unrolling by the preprocessor keeps register-blocked kernels in registers: the software
//! rasterisers we target do not reliably unroll loops over accumulator arrays.

use super::Defines;
use std::collections::{BTreeSet, HashMap};

/// Expands `source` with the given snippets and defines.
pub fn preprocess(
    source: &str,
    snippets: &dyn Fn(&str) -> Option<&'static str>,
    defines: &Defines,
) -> Result<String, String> {
    let mut imported = BTreeSet::new();
    let mut out = String::new();
    let mut values: HashMap<String, i64> = HashMap::new();
    for (name, value) in defines.iter() {
        if let Some(v) = value {
            values.insert(name.to_string(), v as i64);
        }
    }
    let lines: Vec<&str> = source.lines().collect();
    expand(
        &lines,
        snippets,
        defines,
        &mut values,
        &mut imported,
        &mut out,
    )?;
    Ok(out)
}

fn directive(line: &str) -> Option<(&str, &str)> {
    let t = line.trim_start();
    let rest = t.strip_prefix('#')?;
    let (word, arg) = rest.split_once(char::is_whitespace).unwrap_or((rest, ""));
    Some((word, arg.trim()))
}

/// Finds the index of the line that closes the block opened at `start` (`#endfor` or `#endif`),
/// and for `#ifdef` blocks the index of a top-level `#else`.
fn block_end(
    lines: &[&str],
    start: usize,
    open: &[&str],
    close: &str,
) -> Result<(usize, Option<usize>), String> {
    let mut depth = 0usize;
    let mut else_at = None;
    for (i, line) in lines.iter().enumerate().skip(start + 1) {
        if let Some((word, _)) = directive(line) {
            if open.contains(&word) {
                depth += 1;
            } else if word == close {
                if depth == 0 {
                    return Ok((i, else_at));
                }
                depth -= 1;
            } else if word == "else" && depth == 0 && close == "endif" {
                else_at = Some(i);
            }
        }
    }
    Err(format!(
        "line {}: `{}` is never closed by `#{close}`",
        start + 1,
        lines[start].trim()
    ))
}

fn bound(s: &str, values: &HashMap<String, i64>) -> Result<i64, String> {
    s.trim()
        .parse::<i64>()
        .or_else(|_| values.get(s.trim()).copied().ok_or(()))
        .map_err(|_| format!("loop bound '{s}' is neither an integer nor a valued define"))
}

fn substitute(line: &str, values: &HashMap<String, i64>) -> Result<String, String> {
    let mut out = String::with_capacity(line.len());
    let mut rest = line;
    while let Some(pos) = rest.find("${") {
        out.push_str(&rest[..pos]);
        let after = &rest[pos + 2..];
        let end = after
            .find('}')
            .ok_or_else(|| format!("unclosed '${{' in: {line}"))?;
        let name = &after[..end];
        let mut v = 0i64;
        for term in name.split('+') {
            let mut product = 1i64;
            for factor in term.split('*') {
                product *= factor.trim().parse::<i64>().or_else(|_| {
                    values
                        .get(factor.trim())
                        .copied()
                        .ok_or_else(|| format!("'${{{name}}}' names no define or loop variable"))
                })?;
            }
            v += product;
        }
        out.push_str(&v.to_string());
        rest = &after[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

fn expand(
    lines: &[&str],
    snippets: &dyn Fn(&str) -> Option<&'static str>,
    defines: &Defines,
    values: &mut HashMap<String, i64>,
    imported: &mut BTreeSet<String>,
    out: &mut String,
) -> Result<(), String> {
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        match directive(line) {
            Some(("import", name)) => {
                if imported.insert(name.to_string()) {
                    let text =
                        snippets(name).ok_or_else(|| format!("#import {name}: no such snippet"))?;
                    let sub: Vec<&str> = text.lines().collect();
                    expand(&sub, snippets, defines, values, imported, out)?;
                }
                i += 1;
            }
            Some((kind @ ("ifdef" | "ifndef"), name)) => {
                let (end, else_at) = block_end(lines, i, &["ifdef", "ifndef"], "endif")?;
                let set = defines.contains(name);
                let keep = if kind == "ifdef" { set } else { !set };
                let (a, b) = match (keep, else_at) {
                    (true, Some(e)) => (i + 1, e),
                    (true, None) => (i + 1, end),
                    (false, Some(e)) => (e + 1, end),
                    (false, None) => (end, end),
                };
                expand(&lines[a..b], snippets, defines, values, imported, out)?;
                i = end + 1;
            }
            Some(("for", spec)) => {
                let (end, _) = block_end(lines, i, &["for"], "endfor")?;
                let (var, range) = spec
                    .split_once(" in ")
                    .ok_or_else(|| format!("line {}: expected `#for I in A..B`", i + 1))?;
                let (lo, hi) = range
                    .split_once("..")
                    .ok_or_else(|| format!("line {}: expected a range A..B", i + 1))?;
                let (lo, hi) = (bound(lo, values)?, bound(hi, values)?);
                let var = var.trim().to_string();
                let saved = values.get(&var).copied();
                for v in lo..hi {
                    values.insert(var.clone(), v);
                    expand(&lines[i + 1..end], snippets, defines, values, imported, out)?;
                }
                match saved {
                    Some(s) => values.insert(var, s),
                    None => values.remove(&var),
                };
                i = end + 1;
            }
            Some((word @ ("else" | "endif" | "endfor"), _)) => {
                return Err(format!(
                    "line {}: `#{word}` without an opening directive",
                    i + 1
                ));
            }
            _ => {
                out.push_str(&substitute(line, values)?);
                out.push('\n');
                i += 1;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_snippets(_: &str) -> Option<&'static str> {
        Some("fn shared() {}")
    }

    #[test]
    fn flags_loops_and_imports() {
        let mut d = Defines::new();
        d.flag("A");
        d.set("N", 3);
        let src = "#import s\n#import s\n#ifdef A\na\n#else\nnot_a\n#endif\n#ifndef A\nx\n#endif\n#for I in 0..N\nv${I} = ${N};\n#endfor";
        let out = preprocess(src, &no_snippets, &d).unwrap();
        assert_eq!(out, "fn shared() {}\na\nv0 = 3;\nv1 = 3;\nv2 = 3;\n");
        let sums = preprocess(
            "#for I in 0..2\nw${I+N} w${I + 1}\n#endfor",
            &no_snippets,
            &d,
        );
        assert_eq!(sums.unwrap(), "w3 w1\nw4 w2\n");
        let products = preprocess(
            "#for Q in 1..3\nw${4*Q+N*2} ${Q * Q}\n#endfor",
            &no_snippets,
            &d,
        );
        assert_eq!(products.unwrap(), "w10 1\nw14 4\n");
    }

    #[test]
    fn errors_name_the_problem() {
        let d = Defines::new();
        assert!(preprocess("#ifdef A\nx", &no_snippets, &d)
            .unwrap_err()
            .contains("never closed"));
        assert!(preprocess("${Q}", &no_snippets, &d)
            .unwrap_err()
            .contains("Q"));
        assert!(preprocess("${1+Q}", &no_snippets, &d)
            .unwrap_err()
            .contains("1+Q"));
        assert!(preprocess("${2*Q}", &no_snippets, &d)
            .unwrap_err()
            .contains("2*Q"));
        assert!(preprocess("#endif", &no_snippets, &d).is_err());
    }
}
