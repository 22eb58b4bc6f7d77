//! Headless Chromium with WebGPU for `cargo xtask web-test`: Debian's `chromium` package
//! (installed with apt-get when `/usr/bin/chromium` is absent; no other browser download), run
//! with [`FLAGS`] and a fresh profile, its DevTools port read from the profile's
//! `DevToolsActivePort`. Dropping the [`Chromium`] ends it (`SIGTERM`: the browser takes its
//! renderer and GPU processes down; `SIGKILL` after 5 s) and removes the profile. It stays in
//! xtask's process group, so a Ctrl-C reaches it too.
//!
//! On a machine without a GPU, `--enable-unsafe-webgpu` alone gives WebGPU on SwiftShader
//! (adapter `google` / `swiftshader`, a fallback adapter); without it `requestAdapter()` returns
//! null under Linux.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Debian's chromium.
pub const CHROMIUM: &str = "/usr/bin/chromium";

/// The command line besides the profile and the DevTools port. `--no-sandbox`: xtask runs as
/// root on CI. The three background flags keep a page that is not focused from being throttled
/// through a long run.
pub const FLAGS: &[&str] = &[
    "--headless=new",
    "--enable-unsafe-webgpu",
    "--no-sandbox",
    "--window-size=1280,900",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows",
    "--disable-renderer-backgrounding",
    // The GPU process's messages and the page's console in the log too.
    "--enable-logging=stderr",
];

/// Installs Debian's chromium unless it is there.
pub fn ensure_installed() -> Result<(), String> {
    if Path::new(CHROMIUM).is_file() {
        return Ok(());
    }
    println!("web-test: {CHROMIUM} is absent: apt-get install -y chromium (Debian's package)");
    for args in [&["update"][..], &["install", "-y", "chromium"][..]] {
        let s = Command::new("apt-get")
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
            .map_err(|e| format!("apt-get: cannot start: {e}"))?;
        if !s.success() {
            return Err(format!("apt-get {}: {s}", args.join(" ")));
        }
    }
    if Path::new(CHROMIUM).is_file() {
        Ok(())
    } else {
        Err(format!(
            "apt-get installed chromium but {CHROMIUM} is still absent"
        ))
    }
}

/// A running headless browser.
pub struct Chromium {
    child: Child,
    profile: PathBuf,
    /// `ws://127.0.0.1:PORT/devtools/browser/ID`.
    pub ws_url: String,
}

impl Chromium {
    /// Starts it on `about:blank` with a fresh profile in `profile` (removed first), its stderr
    /// into `log`; waits up to 60 s for the DevTools port.
    pub fn launch(profile: &Path, log: &Path) -> Result<Chromium, String> {
        if profile.exists() {
            std::fs::remove_dir_all(profile).map_err(|e| format!("{}: {e}", profile.display()))?;
        }
        std::fs::create_dir_all(profile).map_err(|e| format!("{}: {e}", profile.display()))?;
        let err = std::fs::File::create(log).map_err(|e| format!("{}: {e}", log.display()))?;
        let child = Command::new(CHROMIUM)
            .args(FLAGS)
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("--remote-debugging-port=0")
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .map_err(|e| format!("{CHROMIUM}: cannot start: {e}"))?;
        let mut browser = Chromium {
            child,
            profile: profile.to_path_buf(),
            ws_url: String::new(),
        };
        let port_file = profile.join("DevToolsActivePort");
        let start = Instant::now();
        loop {
            if let Ok(s) = std::fs::read_to_string(&port_file) {
                let mut lines = s.lines();
                if let (Some(port), Some(path)) = (lines.next(), lines.next()) {
                    browser.ws_url = format!("ws://127.0.0.1:{}{}", port.trim(), path.trim());
                    return Ok(browser);
                }
            }
            if let Ok(Some(s)) = browser.child.try_wait() {
                return Err(format!(
                    "chromium exited ({s}) before its DevTools port was up; its log {}:\n{}",
                    log.display(),
                    tail(log, 20)
                ));
            }
            if start.elapsed() > Duration::from_secs(60) {
                return Err(format!(
                    "no {} after 60 s; chromium's log:\n{}",
                    port_file.display(),
                    tail(log, 20)
                ));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Chromium {
    fn drop(&mut self) {
        // /usr/bin/chromium execs the browser, so the child is the browser itself.
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .stderr(Stdio::null())
            .status();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// The last `n` lines of a text file.
pub fn tail(path: &Path, n: usize) -> String {
    let s = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}
