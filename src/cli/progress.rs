//! The progress bar of the batch commands (`complete` on directories, `eval`): drawn on stderr
//! when stderr is a terminal, hidden otherwise; messages printed through it stay on their own
//! lines either way. The same bar shows the driver's first-run kernel compile.

use dcirnet::graph::WarmUpEvent;
use dcirnet::DepthCompleter;
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

/// A bar over `len` items, labelled `what` ("frames", "images").
pub fn bar(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    let template =
        format!("{{bar:40}} {{pos}}/{{len}} {what} [{{elapsed_precise}} < {{eta}}] {{msg}}");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

/// Prints `line` on stderr above the bar (and without it when the bar is hidden).
pub fn message(bar: &ProgressBar, line: &str) {
    bar.suspend(|| eprintln!("{line}"));
}

/// How long a kernel's first dispatch may take before the user is told that the driver is
/// compiling: a warm driver cache answers in milliseconds (a second or two on a loaded machine),
/// a cold one takes seconds for small kernels and minutes for the GEMM bodies on lavapipe.
/// `DCIRNET_COMPILE_NOTICE_SECS` sets it (`off`: never).
fn compile_notice_after() -> Option<Duration> {
    match std::env::var("DCIRNET_COMPILE_NOTICE_SECS") {
        Ok(v) if v.trim() == "off" => None,
        Ok(v) => Some(Duration::from_secs_f64(v.trim().parse().unwrap_or(5.0))),
        Err(_) => Some(Duration::from_secs(5)),
    }
}

/// Set once the notice was printed: a batch that prepares several frame sizes says it once.
static ANNOUNCED: AtomicBool = AtomicBool::new(false);

/// Compiles `completer`'s kernels ahead of its first frame ([`DepthCompleter::warm_up`]) and,
/// once one of them takes longer than [`compile_notice_after`], says on stderr what is
/// happening and that it happens once, then shows `compiling GPU kernels k/N` (a bar on a
/// terminal, one line per kernel otherwise).
pub fn warm_up_with_notice(completer: &DepthCompleter) -> dcirnet::Result<()> {
    let Some(after) = compile_notice_after() else {
        return completer.warm_up(|_| {}).map(|_| ());
    };
    struct State {
        started: Option<Instant>,
        total: usize,
        finished: bool,
        bar: Option<ProgressBar>,
    }
    let adapter = completer.context().adapter_summary();
    let state = Mutex::new(State {
        started: None,
        total: 0,
        finished: false,
        bar: None,
    });
    let wake = Condvar::new();
    let announce = |s: &mut State| {
        if s.bar.is_none() && !ANNOUNCED.swap(true, Ordering::Relaxed) {
            eprintln!(
                "dcirnet: the GPU driver is compiling dcirnet's {} kernels for {adapter}. This \
                 happens once per machine and driver version (the driver caches the result); \
                 on a 2-core CPU adapter it takes about a minute",
                s.total
            );
            let b = bar(s.total, "GPU kernels compiled");
            s.bar = Some(b);
        }
    };
    fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
        m.lock().unwrap_or_else(|e| e.into_inner())
    }
    std::thread::scope(|scope| {
        scope.spawn(|| {
            let mut s = lock(&state);
            while !s.finished {
                let slow = s.started.is_some_and(|t| t.elapsed() >= after);
                if slow {
                    announce(&mut s);
                }
                s = wake
                    .wait_timeout(s, Duration::from_millis(200))
                    .unwrap_or_else(|e| e.into_inner())
                    .0;
            }
        });
        let result = completer.warm_up(|event| {
            let mut s = lock(&state);
            match event {
                WarmUpEvent::Starting { total, .. } => {
                    s.total = total;
                    s.started = Some(Instant::now());
                }
                WarmUpEvent::Done(step) => {
                    s.started = None;
                    if step.elapsed >= after {
                        announce(&mut s);
                    }
                    if let Some(b) = &s.bar {
                        b.inc(1);
                        if b.is_hidden() {
                            eprintln!(
                                "compiling GPU kernels {}/{} ({}: {:.1} s)",
                                step.done,
                                step.total,
                                step.kernel,
                                step.elapsed.as_secs_f64()
                            );
                        }
                    }
                }
            }
        });
        let mut s = lock(&state);
        s.finished = true;
        if let Some(b) = s.bar.take() {
            b.finish_and_clear();
            if result.is_ok() {
                eprintln!("dcirnet: GPU kernels compiled; later runs skip this");
            }
        }
        drop(s);
        wake.notify_all();
        result.map(|_| ())
    })
}
