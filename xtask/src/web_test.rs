//! `cargo xtask web-test [--rgb FILE --depth FILE [--depth-scale S]] [--profile P]
//! [--tolerance T] [--timeout-s N]`: the web page (issue #17) run in headless Chromium on WebGPU, its completed
//! depth checked against the native command line's on the same frame and weights.
//!
//! 1. web-build ([`crate::web_build`]); the frame (the bundled sample by default, else copies of
//!    `--rgb` and `--depth` in the site's `test-input/`);
//! 2. the native reference: `dcirnet complete --rgb --depth --depth-scale --weights
//!    assets/dcirnet-tiny.safetensors -o TARGET/web/native.exr` (the binary built next to this
//!    one);
//! 3. the site served on 127.0.0.1 (a free port), Debian's chromium ([`crate::chromium`]) on
//!    `index.html?autorun=1` (with `&rgb=URL&depth=URL&scale=S` for another frame), driven
//!    through DevTools ([`crate::cdp`]): the page's console and exceptions go to stderr as
//!    `[page] ...`, and `window.dcirnetTest` is polled every second, its `message` printed
//!    whenever it changes, until its `state` is `done` or `error` (or `--timeout-s`, default
//!    1200: the first run compiles every kernel in SwiftShader);
//! 4. a screenshot in `TARGET/web/screenshot.png` (on an error too), then the page's two
//!    download buttons clicked and their files (`TARGET/web/downloads/`) read back: the EXR
//!    must hold the page's depth bit for bit, the 16-bit PNG be within half a unit of it;
//! 5. `depth_b64` (float32 metres, little-endian, row-major) against the native EXR: same size,
//!    max and mean `|browser − native|`, non-finite counts ([`crate::web_depth`]). The
//!    agreement line is printed last; exit 1 when the max exceeds `--tolerance` (default
//!    1e-4 m: float rounding only, the bound the golden tests hold) or a pixel is finite in one map only, 2 on any other failure.
//!
//! The browser and the server are ended on every way out (their guards' drops).

use crate::cdp::{event_line, Cdp, Page};
use crate::chromium::{self, Chromium};
use crate::static_server::StaticServer;
use crate::web_build::{self, copy_file, root, target_dir};
use crate::web_depth::{agreement, base64_decode, f32_le, Agreement};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const USAGE: &str = "usage: cargo xtask web-test [--rgb FILE --depth FILE [--depth-scale S]] \
[--profile cpu|gpu] [--tolerance T] [--timeout-s N]

Builds the web page (web-build), runs it in headless Chromium (Debian's chromium, WebGPU on \
SwiftShader without a GPU) on the bundled sample or the given frame, and compares its completed \
depth with `dcirnet complete` on the same frame and weights.

  --rgb FILE, --depth FILE  another frame (both; default: assets/sample)
  --depth-scale S           units per metre of a 16-bit PNG depth (default 1000)
  --profile cpu|gpu         the page's kernel profile (default: the page's, gpu)
  --tolerance T             max |browser - native| allowed, metres (default 1e-4: float
                            rounding only; the kernels and the reduction order differ)
  --timeout-s N             how long the page may take (default 1200)

The agreement line is printed last; exit 1 on a mismatch, 2 on any other failure.";

struct Options {
    frame: Option<(PathBuf, PathBuf)>,
    scale: f64,
    tolerance: f64,
    timeout: Duration,
    profile: Option<String>,
}

fn options(args: &[String]) -> Result<Options, String> {
    const KNOWN: &[&str] = &[
        "--rgb",
        "--depth",
        "--depth-scale",
        "--tolerance",
        "--timeout-s",
        "--profile",
    ];
    let mut i = 0;
    while i < args.len() {
        if !KNOWN.contains(&args[i].as_str()) {
            return Err(format!(
                "web-test: unexpected argument {:?}\n{USAGE}",
                args[i]
            ));
        }
        if i + 1 >= args.len() {
            return Err(format!("web-test: {} needs a value", args[i]));
        }
        i += 2;
    }
    let number = |name: &str, default: f64| -> Result<f64, String> {
        match crate::flag(args, name) {
            None => Ok(default),
            Some(v) => match v.parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
                _ => Err(format!(
                    "web-test: {name} wants a positive number, got {v:?}"
                )),
            },
        }
    };
    let frame = match (crate::flag(args, "--rgb"), crate::flag(args, "--depth")) {
        (Some(r), Some(d)) => Some((PathBuf::from(r), PathBuf::from(d))),
        (None, None) => None,
        _ => return Err("web-test: --rgb and --depth go together".into()),
    };
    Ok(Options {
        frame,
        scale: number("--depth-scale", 1000.0)?,
        tolerance: number("--tolerance", dcirnet::testing::golden::TOLERANCE)?,
        timeout: Duration::from_secs_f64(number("--timeout-s", 1200.0)?),
        profile: match crate::flag(args, "--profile") {
            None => None,
            Some(p) if p == "cpu" || p == "gpu" => Some(p.to_string()),
            Some(p) => return Err(format!("web-test: --profile is cpu or gpu, not {p:?}")),
        },
    })
}

/// Runs the test; see the module docs.
pub fn run(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return Ok(());
    }
    let opts = options(args)?;
    let agreement = check(&opts)?;
    println!("{}", agreement.line());
    if !agreement.ok() {
        std::process::exit(1);
    }
    Ok(())
}

/// `%`-encodes everything but unreserved characters (for a URL in a query).
fn query_escape(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            b => format!("%{b:02X}"),
        })
        .collect()
}

fn absolute(p: &Path) -> Result<PathBuf, String> {
    std::path::absolute(p).map_err(|e| format!("web-test: {}: {e}", p.display()))
}

fn elapsed(start: Instant) -> String {
    format!("{:.1} s", start.elapsed().as_secs_f64())
}

/// Everything up to the comparison; the guards end the browser and the server on return.
fn check(opts: &Options) -> Result<Agreement, String> {
    let start = Instant::now();
    let root = root();
    let (rgb, depth) = match &opts.frame {
        // Absolute: the native command line runs in the repository root.
        Some((r, d)) => (absolute(r)?, absolute(d)?),
        None => (
            root.join("assets/sample/rgb.png"),
            root.join("assets/sample/depth.png"),
        ),
    };
    for f in [&rgb, &depth] {
        if !f.is_file() {
            return Err(format!("web-test: {} is not a file", f.display()));
        }
    }
    let site = web_build::build()?;
    println!("web-build: site staged in {}", site.display());
    // The frame's path inside the site, for the page's query.
    let inputs = match &opts.frame {
        None => None,
        Some(_) => {
            let name = |p: &Path, stem: &str| match p.extension().and_then(|e| e.to_str()) {
                Some(e) => format!("test-input/{stem}.{e}"),
                None => format!("test-input/{stem}"),
            };
            let (r, d) = (name(&rgb, "rgb"), name(&depth, "depth"));
            copy_file(&rgb, &site.join(&r))?;
            copy_file(&depth, &site.join(&d))?;
            Some((r, d))
        }
    };

    let out = target_dir().join("web");
    let native = native_reference(&rgb, &depth, opts.scale, &out.join("native.exr"))?;
    println!(
        "web-test: native CLI: {}x{} in {} (since start)",
        native.width,
        native.height,
        elapsed(start)
    );

    chromium::ensure_installed()?;
    let server = StaticServer::start(&site, 0)?;
    let base = server.url();
    let mut url = match &inputs {
        None => format!("{base}/index.html?autorun=1"),
        Some((r, d)) => format!(
            "{base}/index.html?autorun=1&rgb={}&depth={}&scale={}",
            query_escape(&format!("{base}/{r}")),
            query_escape(&format!("{base}/{d}")),
            opts.scale
        ),
    };
    if let Some(p) = &opts.profile {
        url.push_str(&format!("&profile={p}"));
    }
    let browser = Chromium::launch(&out.join("chromium-profile"), &out.join("chromium.log"))?;
    let mut cdp = Cdp::connect(&browser.ws_url)?;
    let page = Page::open(&mut cdp)?;
    let t = Duration::from_secs(30);
    for domain in [
        "Runtime.enable",
        "Log.enable",
        "Page.enable",
        "Inspector.enable",
    ] {
        page.call(&mut cdp, domain, json!({}), t)?;
    }
    println!("web-test: chromium {} on {url}", chromium_version());
    let nav = page.call(&mut cdp, "Page.navigate", json!({"url": url}), t)?;
    if let Some(e) = nav.get("errorText").and_then(Value::as_str) {
        return Err(format!("web-test: loading {url}: {e}"));
    }

    let page_start = Instant::now();
    let deadline = page_start + opts.timeout;
    let status_expr = "(() => { const t = window.dcirnetTest; \
                       return t ? {state: String(t.state), message: String(t.message ?? '')} : null; })()";
    let (mut last_message, mut state) = (None::<String>, String::new());
    loop {
        cdp.pump(Duration::from_secs(1))?;
        print_events(&mut cdp)?;
        let left = deadline.saturating_duration_since(Instant::now());
        let s = page.eval(&mut cdp, status_expr, left.max(Duration::from_secs(5)))?;
        print_events(&mut cdp)?;
        if !s.is_null() {
            state = s["state"].as_str().unwrap_or("").to_string();
            let message = s["message"].as_str().unwrap_or("").to_string();
            if last_message.as_ref() != Some(&message) {
                println!("web-test: [{}] {state}: {message}", elapsed(page_start));
                last_message = Some(message);
            }
            if state == "done" || state == "error" {
                break;
            }
        }
        if Instant::now() >= deadline {
            break;
        }
    }

    let shot = out.join("screenshot.png");
    match screenshot(&mut cdp, &page, &shot) {
        Ok(()) => println!("web-test: screenshot {}", shot.display()),
        Err(e) => eprintln!("web-test: no screenshot: {e}"),
    }
    print_events(&mut cdp)?;
    let crashes = gpu_process_crashes(&out.join("chromium.log"));
    match state.as_str() {
        "done" => {}
        "error" => {
            return Err(format!(
                "web-test: the page failed after {}: {}{crashes}",
                elapsed(page_start),
                last_message.unwrap_or_default()
            ))
        }
        _ => {
            return Err(format!(
                "web-test: the page was not done after {} s (state {:?}, message {:?}; \
                 window.dcirnetTest {}){crashes}",
                opts.timeout.as_secs(),
                state,
                last_message.unwrap_or_default(),
                if state.is_empty() { "never set" } else { "set" }
            ))
        }
    }

    let r = page.eval(
        &mut cdp,
        "(() => { const t = window.dcirnetTest; return {width: t.width, height: t.height, \
         frame_ms: t.frame_ms, depth_b64: t.depth_b64}; })()",
        Duration::from_secs(120),
    )?;
    print_events(&mut cdp)?;
    let downloads = out.join("downloads");
    let _ = std::fs::remove_dir_all(&downloads);
    let exr = download(
        &mut cdp,
        &page,
        &downloads,
        "download-exr",
        "completed-depth.exr",
    )?;
    let png = download(
        &mut cdp,
        &page,
        &downloads,
        "download-png",
        "completed-depth.png",
    )?;
    print_events(&mut cdp)?;
    drop(cdp);
    drop(browser);
    drop(server);

    let (w, h) = (r["width"].as_u64(), r["height"].as_u64());
    let (Some(w), Some(h)) = (w, h) else {
        return Err(format!(
            "web-test: dcirnetTest.width/height are not numbers: {} {}",
            r["width"], r["height"]
        ));
    };
    let b64 = r["depth_b64"]
        .as_str()
        .ok_or("web-test: dcirnetTest.depth_b64 is not a string")?;
    let values = f32_le(&base64_decode(b64).map_err(|e| format!("web-test: depth_b64: {e}"))?)
        .map_err(|e| format!("web-test: depth_b64: {e}"))?;
    if values.len() as u64 != w * h {
        return Err(format!(
            "web-test: depth_b64 holds {} values for {w}x{h}",
            values.len()
        ));
    }
    if (w, h) != (native.width as u64, native.height as u64) {
        return Err(format!(
            "web-test: the browser's depth is {w}x{h}, the native {}x{}",
            native.width, native.height
        ));
    }
    // The page's "Download … (EXR)" button: the file a visitor gets holds the page's depth.
    let saved = dcirnet::io::depth::read_depth(&exr)
        .map_err(|e| format!("web-test: the page's download: {e}"))?;
    let same = saved.metres.len() == values.len()
        && saved
            .metres
            .iter()
            .zip(&values)
            .all(|(a, b)| a.to_bits() == b.to_bits());
    if !same {
        return Err(format!(
            "web-test: the page's EXR download {} differs from the depth it showed",
            exr.display()
        ));
    }
    println!(
        "web-test: the page's EXR download {} reads back as its depth, bit for bit",
        exr.display()
    );
    // The 16-bit PNG is in the frame's units per metre: within half a unit of the depth.
    let options = dcirnet::io::depth::DepthReadOptions {
        units_per_metre: opts.scale as f32,
        exr_channel: None,
    };
    let units = dcirnet::io::depth::read_depth_with(&png, &options)
        .map_err(|e| format!("web-test: the page's PNG download: {e}"))?;
    let half_unit = 0.5 / opts.scale + 1e-6;
    let worst = units
        .metres
        .iter()
        .zip(&values)
        .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
        .fold(0.0, f64::max);
    if units.metres.len() != values.len() || worst > half_unit {
        return Err(format!(
            "web-test: the page's PNG download {} is {worst:.2e} m off its depth (half a unit: \
             {half_unit:.2e} m)",
            png.display()
        ));
    }
    println!(
        "web-test: the page's 16-bit PNG download {} is within half a unit of its depth \
         (max {worst:.2e} m)",
        png.display()
    );
    println!(
        "web-test: the page's frame: {w}x{h}, frame_ms {}; whole test {}",
        r["frame_ms"],
        elapsed(start)
    );
    agreement(&values, &native.metres, opts.tolerance)
}

/// Prints and clears the console and log events (`[page] ...` on stderr); errors when the
/// page's renderer crashed.
fn print_events(cdp: &mut Cdp) -> Result<(), String> {
    let mut crashed = false;
    for (method, params, _) in cdp.events.drain(..) {
        if let Some(line) = event_line(&method, &params) {
            eprintln!("[page] {line}");
        }
        crashed |= method == "Inspector.targetCrashed";
    }
    if crashed {
        Err("web-test: the page's renderer crashed (Inspector.targetCrashed)".into())
    } else {
        Ok(())
    }
}

/// The GPU process's deaths that chromium logged (a lost WebGPU device's usual cause: an exit
/// code of 5 or 9 has been memory running out), as lines to append to an error; empty if none.
fn gpu_process_crashes(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("GPU process exited unexpectedly"))
        .collect();
    if lines.is_empty() {
        return String::new();
    }
    format!(
        "\nchromium's log ({}):\n{}\n(exit code 9: killed, by the kernel's OOM killer if dmesg says so; \
         5: a trap, as on an allocation failure)",
        log.display(),
        lines.join("\n")
    )
}

fn screenshot(cdp: &mut Cdp, page: &Page, path: &Path) -> Result<(), String> {
    // The whole page: the point cloud is below the fold of the window.
    let clip = full_page(cdp, page)?;
    let r = page.call(
        cdp,
        "Page.captureScreenshot",
        json!({"format": "png", "captureBeyondViewport": true, "clip": clip}),
        Duration::from_secs(120),
    )?;
    let png = base64_decode(r["data"].as_str().ok_or("no data")?)?;
    std::fs::write(path, png).map_err(|e| format!("{}: {e}", path.display()))
}

/// Clicks the page's button `button` with downloads allowed into `dir` and waits for its file
/// `name` (at most 60 s); returns its path.
fn download(
    cdp: &mut Cdp,
    page: &Page,
    dir: &Path,
    button: &str,
    name: &str,
) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let t = Duration::from_secs(30);
    let dir_text = dir
        .to_str()
        .ok_or("web-test: the download folder is not UTF-8")?;
    cdp.call(
        None,
        "Browser.setDownloadBehavior",
        json!({"behavior": "allow", "downloadPath": dir_text}),
        t,
    )?;
    let click = format!("document.getElementById('{button}').click(), true");
    page.eval(cdp, &click, t)?;
    let file = dir.join(name);
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        cdp.pump(Duration::from_millis(500))?;
        let partial = std::fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .any(|e| e.path().extension().is_some_and(|x| x == "crdownload"))
            })
            .unwrap_or(false);
        if !partial && std::fs::metadata(&file).is_ok_and(|m| m.len() > 0) {
            return Ok(file);
        }
    }
    Err(format!(
        "web-test: clicking the page's {button} saved no {} within 60 s",
        file.display()
    ))
}

/// The page's whole layout as a screenshot clip.
fn full_page(cdp: &mut Cdp, page: &Page) -> Result<Value, String> {
    let m = page.call(
        cdp,
        "Page.getLayoutMetrics",
        json!({}),
        Duration::from_secs(30),
    )?;
    let size = &m["cssContentSize"];
    let (w, h) = (size["width"].as_f64(), size["height"].as_f64());
    let (Some(w), Some(h)) = (w, h) else {
        return Err(format!("Page.getLayoutMetrics: no content size in {m}"));
    };
    Ok(json!({"x": 0, "y": 0, "width": w, "height": h, "scale": 1}))
}

fn chromium_version() -> String {
    Command::new(chromium::CHROMIUM)
        .arg("--version")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "?".into())
}

/// `dcirnet complete` on the frame with the bundled weights, read back.
fn native_reference(
    rgb: &Path,
    depth: &Path,
    scale: f64,
    exr: &Path,
) -> Result<dcirnet::io::DepthMap, String> {
    let root = root();
    println!("web-test: cargo build --release --bin dcirnet (the native reference)");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let s = Command::new(cargo)
        .current_dir(&root)
        .args(["build", "--release", "--bin", "dcirnet"])
        .status()
        .map_err(|e| format!("cargo build --bin dcirnet: {e}"))?;
    if !s.success() {
        return Err(format!("cargo build --bin dcirnet: {s}"));
    }
    let exe = std::env::current_exe().map_err(|e| format!("cannot find xtask itself: {e}"))?;
    let bin = exe.with_file_name(format!("dcirnet{}", std::env::consts::EXE_SUFFIX));
    if let Some(dir) = exr.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let _ = std::fs::remove_file(exr);
    let mut cmd = Command::new(&bin);
    cmd.current_dir(&root)
        .arg("complete")
        .arg("--rgb")
        .arg(rgb)
        .arg("--depth")
        .arg(depth)
        .arg("--depth-scale")
        .arg(scale.to_string())
        .arg("--weights")
        .arg(root.join("assets/dcirnet-tiny.safetensors"))
        .arg("-o")
        .arg(exr);
    println!("web-test: {cmd:?}");
    let o = cmd
        .output()
        .map_err(|e| format!("{}: cannot start: {e}", bin.display()))?;
    if !o.status.success() {
        return Err(format!(
            "dcirnet complete: {}\n{}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    dcirnet::io::depth::read_depth(exr).map_err(|e| format!("{}: {e}", exr.display()))
}
