//! Lists `shaders/*.wgsl` and `shaders/shared/*.wgsl` into the shader table that
//! `src/shader/sources.rs` includes, so that every WGSL file in the folder is compiled in.

use std::fmt::Write as _;
use std::path::Path;

fn table(dir: &Path, prefix: &str) -> String {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .map(|entry| entry.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .map(|p| {
            p.file_stem()
                .and_then(|s| s.to_str())
                .expect("a UTF-8 shader name")
                .to_string()
        })
        .collect();
    names.sort();
    let mut out = String::from("&[\n");
    for name in names {
        let path = dir.join(format!("{name}.wgsl"));
        writeln!(
            out,
            "    ({:?}, include_str!({:?})),",
            format!("{prefix}{name}"),
            path.display().to_string()
        )
        .expect("writing to a string");
    }
    out.push(']');
    out
}

fn main() {
    let manifest = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let root = Path::new(&manifest).join("shaders");
    println!("cargo:rerun-if-changed=shaders");
    let code = format!(
        "/// Kernels: one file per kernel family and profile.\n\
         const SHADERS: &[(&str, &str)] = {};\n\n\
         /// Snippets shared between kernels (`#import name`).\n\
         const SNIPPETS: &[(&str, &str)] = {};\n",
        table(&root, ""),
        table(&root.join("shared"), "shared/")
    );
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("shaders.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));
}
