//! `dcirnet serve`: depth completion as a long-lived local HTTP/1.1 service, so that a robot's
//! perception nodes send frames over a socket instead of loading the model per frame.
//!
//! - [`routes`]: the endpoints, limits and timeouts;
//! - [`request`]: the completion form; [`reply`]: the outputs and their encodings;
//! - [`worker`]: the one GPU thread, its bounded queue and the prepared networks;
//! - [`health`]: readiness and warm-up progress; [`metrics`]: Prometheus counters;
//! - [`api_error`]: errors as replies.
//!
//! The server binds to loopback unless told otherwise, warms up (prepares the network and runs
//! a synthetic frame) while `/healthz` answers 503, and stops on SIGTERM or Ctrl-C: it stops
//! accepting, finishes the requests in flight, and exits 0. A GPU failure ends it with exit
//! code [`EXIT_GPU_FAILED`], for a supervisor to restart it.

pub mod api_error;
pub mod health;
pub mod metrics;
pub mod reply;
pub mod request;
pub mod routes;
pub mod worker;

use crate::cli::default_weights::weights_path;
use crate::cli::serve::health::Health;
use crate::cli::serve::routes::{AppState, Limits};
use crate::cli::serve::worker::{WorkerSetup, MAX_PREPARED};
use dcirnet::io::input::DepthRange;
use dcirnet::{DcirNet, Error, Result};
use std::io::Write;
use std::net::SocketAddr;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The default address: loopback only.
pub const DEFAULT_BIND: &str = "127.0.0.1:8912";

/// Exit code after a GPU failure (device lost, driver error).
pub const EXIT_GPU_FAILED: u8 = 3;

/// The warm-up frame size when `--size` is not given.
pub const DEFAULT_WARMUP: (usize, usize) = (240, 320);

/// What `serve` was asked to do.
pub struct ServeArgs<'a> {
    /// `--weights`.
    pub weights: Option<&'a Path>,
    /// `--bind`.
    pub bind: SocketAddr,
    /// `--size H W`: the network size of requests that give none (and of the warm-up).
    pub size: Option<(usize, usize)>,
    /// `--max-queue`.
    pub max_queue: usize,
    /// `--max-body-mb`.
    pub max_body_mb: f64,
    /// `--max-pixels`.
    pub max_pixels: u64,
    /// `--timeout`, seconds.
    pub timeout_s: f64,
}

/// Runs the server until SIGTERM, Ctrl-C or a GPU failure.
pub fn serve(args: &ServeArgs) -> Result<ExitCode> {
    if !(args.max_body_mb.is_finite() && args.max_body_mb > 0.0) {
        return Err(Error::argument(
            "--max-body-mb",
            format!(
                "must be a positive number of megabytes, got {}",
                args.max_body_mb
            ),
        ));
    }
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0) {
        return Err(Error::argument(
            "--timeout",
            format!(
                "must be a positive number of seconds, got {}",
                args.timeout_s
            ),
        ));
    }
    if let Some(size) = args.size {
        crate::cli::check_size(size)?;
    }
    let weights = weights_path(args.weights)?;
    let net = DcirNet::open(&weights)?;
    let limits = Limits {
        max_queue: args.max_queue,
        max_body: (args.max_body_mb * 1024.0 * 1024.0) as u64,
        max_pixels: args.max_pixels,
        timeout: Duration::from_secs_f64(args.timeout_s),
    };
    let warmup = args.size.unwrap_or(DEFAULT_WARMUP);
    let info = serde_json::json!({
        "version": env!("CARGO_PKG_VERSION"),
        "weights": weights.display().to_string(),
        "model": serde_json::from_str::<serde_json::Value>(&net.config().to_json()).unwrap_or_default(),
        "network_size": args.size.map(|(h, w)| [h, w]),
        "network_size_note": if args.size.is_some() { "every frame is resampled to network_size unless the request gives a size" } else { "each frame runs at its own size unless the request gives a size" },
        "warmup_frame": [warmup.0, warmup.1],
        "max_prepared_sizes": MAX_PREPARED,
        "limits": {
            "max_queue": limits.max_queue,
            "max_body_bytes": limits.max_body,
            "max_pixels": limits.max_pixels,
            "timeout_s": args.timeout_s,
        },
    });

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("dcirnet-http")
        .build()
        .map_err(|e| Error::Gpu {
            action: "starting the HTTP runtime".into(),
            reason: e.to_string(),
        })?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(args.bind))
        .map_err(|e| Error::file(args.bind.to_string(), format!("cannot listen: {e}")))?;
    let addr = listener
        .local_addr()
        .map_err(|e| Error::file(args.bind.to_string(), e.to_string()))?;
    if !addr.ip().is_loopback() {
        eprintln!(
            "dcirnet serve: warning: listening on {addr}, not loopback: anyone who can reach it can use this GPU"
        );
    }
    println!("dcirnet serve: listening on http://{addr}");
    let _ = std::io::stdout().flush();

    let health = Arc::new(Health::default());
    let gpu_failed = Arc::new(AtomicBool::new(false));
    let fatal = Arc::new(tokio::sync::Notify::new());
    let (worker, thread) = {
        let (gpu_failed, fatal) = (gpu_failed.clone(), fatal.clone());
        worker::spawn(
            WorkerSetup {
                net,
                depth_range: DepthRange::ANY,
                default_net_size: args.size,
                warmup_frame: warmup,
                max_queue: args.max_queue,
            },
            health.clone(),
            move || {
                gpu_failed.store(true, Ordering::SeqCst);
                fatal.notify_one();
            },
        )
        .map_err(|e| Error::Gpu {
            action: "starting the GPU worker thread".into(),
            reason: e.to_string(),
        })?
    };
    let state = Arc::new(AppState {
        worker,
        health: health.clone(),
        metrics: Default::default(),
        limits,
        default_net_size: args.size,
        info,
        admitted: AtomicUsize::new(0),
    });
    let app = routes::router(state.clone());
    let served = runtime.block_on(async move {
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown_signal(fatal))
            .await
    });
    // The routes are gone: dropping the last queue handle lets the worker finish and return.
    drop(state);
    let worker_ended = thread.join().is_ok();
    runtime.shutdown_timeout(Duration::from_secs(1));
    if gpu_failed.load(Ordering::SeqCst) || !worker_ended {
        let why = match health.report().state {
            health::State::Failed(msg) => msg,
            _ => "the GPU worker thread panicked".into(),
        };
        eprintln!("dcirnet: serve: the GPU failed: {why}; exiting (restart the server)");
        return Ok(ExitCode::from(EXIT_GPU_FAILED));
    }
    served.map_err(|e| Error::file(addr.to_string(), format!("serving failed: {e}")))?;
    eprintln!("dcirnet serve: stopped");
    Ok(ExitCode::SUCCESS)
}

/// Ctrl-C, SIGTERM, or a GPU failure.
async fn shutdown_signal(fatal: Arc<tokio::sync::Notify>) {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => eprintln!("dcirnet serve: interrupted; finishing the requests in flight"),
        _ = term => eprintln!("dcirnet serve: SIGTERM; finishing the requests in flight"),
        _ = fatal.notified() => {},
    }
}
