//! `cargo xtask web-build` and `cargo xtask web-serve [--port 8080]`: the browser page
//! (issue #17) built and staged as a static site, and served to a person with a browser.
//!
//! web-build:
//! 1. a `wasm-bindgen` command line of exactly the `wasm-bindgen` crate's version in
//!    `Cargo.lock`: the one on `PATH` if its `--version` matches, else
//!    `TARGET/tools/bin/wasm-bindgen`, installed there first with `cargo install
//!    wasm-bindgen-cli --version =V --locked --root TARGET/tools` (minutes, once; without
//!    `--locked` when the registry lacks a version its lock file names);
//! 2. `cargo build --release --target wasm32-unknown-unknown -p dcirnet-web`;
//! 3. the site staged afresh in `TARGET/web/site/`: everything in `web/www/`, `pkg/` from
//!    `wasm-bindgen --target web --no-typescript`, and the bundled model and sample frame under
//!    `assets/` (`dcirnet-tiny.safetensors`, `sample/{rgb.png,depth.png,intrinsics.json}`).
//!
//! `TARGET` is `$CARGO_TARGET_DIR` or the repository's `target/`. The site's path is printed
//! last. web-serve builds, then serves the site on 127.0.0.1 until Ctrl-C
//! ([`crate::static_server`]).

use crate::static_server::StaticServer;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask is inside the repository")
        .to_path_buf()
}

/// Cargo's target folder: `$CARGO_TARGET_DIR` (relative to the current folder, as cargo takes
/// it) or the repository's `target/`.
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(d) if !d.is_empty() => {
            std::path::absolute(d).unwrap_or_else(|_| root().join("target"))
        }
        _ => root().join("target"),
    }
}

fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".into())
}

/// Runs `cmd` with its output on the terminal; errors unless it exits 0.
fn status(cmd: &mut Command, what: &str) -> Result<(), String> {
    let s = cmd
        .status()
        .map_err(|e| format!("{what}: cannot start: {e}"))?;
    if s.success() {
        Ok(())
    } else {
        Err(format!("{what}: {s}"))
    }
}

/// The version of the `name` package in `Cargo.lock` (the first, if several).
pub fn locked_version(lock: &str, name: &str) -> Option<String> {
    let want = format!("name = \"{name}\"");
    let mut lines = lock.lines();
    while let Some(l) = lines.next() {
        if l.trim() == want {
            let v = lines.next()?.trim();
            return Some(
                v.strip_prefix("version = \"")?
                    .strip_suffix('"')?
                    .to_string(),
            );
        }
    }
    None
}

/// The version a `wasm-bindgen` command prints (`wasm-bindgen 0.2.130` → `0.2.130`), `None` if
/// it does not run.
fn cli_version(bin: &Path) -> Option<String> {
    let o = Command::new(bin).arg("--version").output().ok()?;
    if !o.status.success() {
        return None;
    }
    let s = String::from_utf8_lossy(&o.stdout);
    Some(s.split_whitespace().nth(1)?.to_string())
}

/// A `wasm-bindgen` command line of the locked version, installed if need be; see the module
/// docs.
pub fn wasm_bindgen() -> Result<PathBuf, String> {
    let lock = std::fs::read_to_string(root().join("Cargo.lock"))
        .map_err(|e| format!("Cargo.lock: {e}"))?;
    let version = locked_version(&lock, "wasm-bindgen")
        .ok_or("Cargo.lock has no wasm-bindgen package (is web/ a workspace member?)")?;
    let on_path = PathBuf::from("wasm-bindgen");
    match cli_version(&on_path) {
        Some(v) if v == version => {
            println!("web-build: wasm-bindgen {v} on PATH");
            return Ok(on_path);
        }
        Some(v) => println!("web-build: wasm-bindgen on PATH is {v}, Cargo.lock has {version}"),
        None => {}
    }
    let tools = target_dir().join("tools");
    let local = tools
        .join("bin")
        .join(format!("wasm-bindgen{}", std::env::consts::EXE_SUFFIX));
    if cli_version(&local).as_deref() == Some(version.as_str()) {
        println!("web-build: wasm-bindgen {version} at {}", local.display());
        return Ok(local);
    }
    println!(
        "web-build: installing wasm-bindgen-cli {version} into {} (cargo install: takes minutes, once)",
        tools.display()
    );
    let install = |locked: bool| {
        let mut c = Command::new(cargo());
        c.args(["install", "wasm-bindgen-cli", "--version"])
            .arg(format!("={version}"))
            .arg("--root")
            .arg(&tools)
            .arg("--force");
        if locked {
            c.arg("--locked");
        }
        status(&mut c, "cargo install wasm-bindgen-cli")
    };
    if let Err(e) = install(true) {
        // The registry may lack a version that wasm-bindgen-cli's own lock file names.
        println!("web-build: {e}; again without --locked (dependencies as the registry has them)");
        install(false)?;
    }
    match cli_version(&local) {
        Some(v) if v == version => Ok(local),
        other => Err(format!(
            "{} reports version {other:?} after the install, wanted {version}",
            local.display()
        )),
    }
}

/// Copies the folder `from` into `to` (created), recursively.
pub fn copy_dir(from: &Path, to: &Path) -> Result<(), String> {
    std::fs::create_dir_all(to).map_err(|e| format!("{}: {e}", to.display()))?;
    let entries = std::fs::read_dir(from).map_err(|e| format!("{}: {e}", from.display()))?;
    for entry in entries {
        let entry = entry.map_err(|e| format!("{}: {e}", from.display()))?;
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        if src.is_dir() {
            copy_dir(&src, &dst)?;
        } else {
            copy_file(&src, &dst)?;
        }
    }
    Ok(())
}

/// Copies one file, creating the destination's folder.
pub fn copy_file(from: &Path, to: &Path) -> Result<(), String> {
    if let Some(dir) = to.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    std::fs::copy(from, to)
        .map(|_| ())
        .map_err(|e| format!("copy {} to {}: {e}", from.display(), to.display()))
}

/// Builds and stages the site; returns its folder (see the module docs).
pub fn build() -> Result<PathBuf, String> {
    let root = root();
    let www = root.join("web/www");
    if !www.join("index.html").is_file() {
        return Err(format!(
            "{} is missing: no page to stage",
            www.join("index.html").display()
        ));
    }
    let bindgen = wasm_bindgen()?;
    println!("web-build: cargo build --release --target wasm32-unknown-unknown -p dcirnet-web");
    status(
        Command::new(cargo()).current_dir(&root).args([
            "build",
            "--release",
            "--target",
            "wasm32-unknown-unknown",
            "-p",
            "dcirnet-web",
        ]),
        "cargo build -p dcirnet-web (wasm32)",
    )?;
    let wasm = target_dir().join("wasm32-unknown-unknown/release/dcirnet_web.wasm");
    let site = target_dir().join("web/site");
    if site.exists() {
        std::fs::remove_dir_all(&site).map_err(|e| format!("{}: {e}", site.display()))?;
    }
    copy_dir(&www, &site)?;
    println!("web-build: wasm-bindgen --target web {}", wasm.display());
    status(
        Command::new(&bindgen)
            .args(["--target", "web", "--no-typescript", "--out-dir"])
            .arg(site.join("pkg"))
            .arg(&wasm),
        "wasm-bindgen",
    )?;
    copy_file(
        &root.join("assets/dcirnet-tiny.safetensors"),
        &site.join("assets/dcirnet-tiny.safetensors"),
    )?;
    for f in ["rgb.png", "depth.png", "intrinsics.json"] {
        copy_file(
            &root.join("assets/sample").join(f),
            &site.join("assets/sample").join(f),
        )?;
    }
    Ok(site)
}

/// `cargo xtask web-build`.
pub fn run_build(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("usage: cargo xtask web-build\n\n{}", doc_usage());
        return Ok(());
    }
    if let Some(a) = args.first() {
        return Err(format!("web-build: unexpected argument {a:?}"));
    }
    let site = build()?;
    println!("web-build: site staged in {}", site.display());
    Ok(())
}

/// `cargo xtask web-serve [--port P]`.
pub fn run_serve(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!(
            "usage: cargo xtask web-serve [--port 8080]\n\nweb-build, then serves the site on \
             127.0.0.1:PORT until Ctrl-C.\n\n{}",
            doc_usage()
        );
        return Ok(());
    }
    let port: u16 = match crate::flag(args, "--port") {
        Some(p) => p.parse().map_err(|_| format!("bad --port {p:?}"))?,
        None => 8080,
    };
    let site = build()?;
    println!("web-build: site staged in {}", site.display());
    let server = StaticServer::start(&site, port)?;
    println!(
        "web-serve: {}/index.html (the bundled sample: {}/index.html?autorun=1); Ctrl-C stops",
        server.url(),
        server.url()
    );
    loop {
        std::thread::park();
    }
}

fn doc_usage() -> &'static str {
    "Builds the page's wasm (dcirnet-web) with wasm-bindgen of the version in Cargo.lock \
     (installed into TARGET/tools if need be) and stages web/www/, pkg/ and the bundled model \
     and sample in TARGET/web/site/."
}
