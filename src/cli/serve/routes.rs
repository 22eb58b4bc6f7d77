//! The HTTP routes: `POST /v1/complete`, `GET /healthz`, `GET /v1/info`, `GET /metrics`.
//!
//! A completion goes: readiness, body size (from `Content-Length`, before reading), admission
//! (at most `max_queue` waiting plus one running, else 503 at once), the form, decoding on a
//! blocking thread (the command line's readers, through [`BytesDir`]), the GPU worker's queue,
//! and the encoding of the outputs; all of it under the per-request timeout.

use crate::cli::complete::CameraSpec;
use crate::cli::serve::api_error::ApiError;
use crate::cli::serve::health::{Health, State};
use crate::cli::serve::metrics::{Gauges, Metrics};
use crate::cli::serve::reply::{self, DepthFormat, Frame};
use crate::cli::serve::request::{read_form, FrameForm};
use crate::cli::serve::worker::{Done, Job, WorkerHandle};
use axum::extract::{FromRequest, Multipart, Request, State as AxumState};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use dcirnet::io::bytes::BytesDir;
use dcirnet::io::depth::{DepthMap, DepthReadOptions};
use dcirnet::io::image::RgbImage;
use dcirnet::io::intrinsics::{Intrinsics, TRANSCG_RESOLUTION};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The server's limits.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Frames waiting for the GPU at most (one more may be running).
    pub max_queue: usize,
    /// Request bodies, bytes.
    pub max_body: u64,
    /// Pixels of an uploaded image, as its header claims.
    pub max_pixels: u64,
    /// A request's whole time.
    pub timeout: Duration,
}

/// What every route shares.
pub struct AppState {
    /// The GPU worker's queue.
    pub worker: WorkerHandle,
    /// Readiness.
    pub health: Arc<Health>,
    /// Counters.
    pub metrics: Metrics,
    /// The limits.
    pub limits: Limits,
    /// The network size when a request gives none.
    pub default_net_size: Option<(usize, usize)>,
    /// `/v1/info`'s fixed part (model, weights, limits).
    pub info: serde_json::Value,
    /// Completion requests admitted and not yet answered.
    pub admitted: AtomicUsize,
}

/// The router.
pub fn router(state: Arc<AppState>) -> Router {
    let body_limit = usize::try_from(state.limits.max_body).unwrap_or(usize::MAX);
    Router::new()
        .route("/v1/complete", post(complete))
        .route("/healthz", get(healthz))
        .route("/v1/info", get(info))
        .route("/metrics", get(metrics))
        // `complete` refuses a too large Content-Length before reading; this limit stops a
        // body without one (chunked) while it is read.
        .layer(axum::extract::DefaultBodyLimit::max(body_limit))
        .with_state(state)
}

/// Counts a slot among the admitted requests, released on drop (whatever the outcome).
struct Admission<'a>(&'a AtomicUsize);

impl Drop for Admission<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

async fn complete(AxumState(state): AxumState<Arc<AppState>>, request: Request) -> Response {
    let start = Instant::now();
    let result =
        match tokio::time::timeout(state.limits.timeout, complete_inner(&state, request, start))
            .await
        {
            Ok(r) => r,
            Err(_) => Err(ApiError::new(
                StatusCode::GATEWAY_TIMEOUT,
                "timeout",
                format!(
                    "the request took over the server's timeout of {} s",
                    state.limits.timeout.as_secs_f64()
                ),
            )),
        };
    let response = match result {
        Ok(r) => r,
        Err(e) => {
            state.metrics.error(e.kind);
            e.into_response()
        }
    };
    state
        .metrics
        .request("/v1/complete", response.status().as_u16());
    response
}

/// A decoded frame, with the directory its files are in (its outputs are written there too).
struct Decoded {
    dir: BytesDir,
    rgb: RgbImage,
    raw: DepthMap,
    camera: Option<Intrinsics>,
}

async fn complete_inner(
    state: &AppState,
    request: Request,
    start: Instant,
) -> Result<Response, ApiError> {
    if !state.health.is_ready() {
        return Err(not_ready(&state.health));
    }
    let limit = state.limits.max_body;
    let claimed = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if let Some(n) = claimed.filter(|&n| n > limit) {
        return Err(ApiError::too_large(format!(
            "request body of {n} bytes is over the limit of {limit} bytes (--max-body-mb)"
        )));
    }
    if state.admitted.fetch_add(1, Ordering::SeqCst) > state.limits.max_queue {
        state.admitted.fetch_sub(1, Ordering::SeqCst);
        return Err(ApiError::unavailable(
            "queue_full",
            format!(
                "the queue is full ({} frames waiting, --max-queue {}); retry later",
                state.worker.waiting(),
                state.limits.max_queue
            ),
            1,
        ));
    }
    let _admission = Admission(&state.admitted);
    let accept = DepthFormat::from_accept(request.headers());
    let multipart = Multipart::from_request(request, &())
        .await
        .map_err(|e| ApiError::bad_request(e.body_text()))?;
    let form = read_form(multipart).await?;
    let format = form.format.or(accept).unwrap_or(DepthFormat::Npy);
    let (outputs, depth_scale) = (form.outputs, form.depth_scale);
    let net_size = form.net_size.or(state.default_net_size);
    let max_pixels = state.limits.max_pixels;
    let decode_start = Instant::now();
    let decoded = blocking(move || decode(form, max_pixels)).await??;
    let decode_time = decode_start.elapsed();

    let (reply, answer) = tokio::sync::oneshot::channel();
    let job = Job {
        rgb: decoded.rgb,
        raw: decoded.raw,
        net_size,
        queued: Instant::now(),
        reply,
    };
    // Kept for the outputs; the job owns the frame while it runs.
    let (rgb_keep, raw_keep) = (job.rgb.clone(), job.raw.clone());
    if state.worker.submit(job).is_err() {
        return Err(ApiError::unavailable(
            "queue_full",
            format!(
                "the queue is full (--max-queue {}); retry later",
                state.limits.max_queue
            ),
            1,
        ));
    }
    let done: Done = match answer.await {
        Ok(Ok(done)) => done,
        Ok(Err(e)) if crate::cli::serve::worker::is_gpu_failure(&e) => {
            return Err(ApiError::gpu_failed(&e))
        }
        Ok(Err(e)) => return Err(ApiError::from_input(e)),
        Err(_) => {
            return Err(ApiError::unavailable(
                "shutting_down",
                "the GPU worker stopped; the server is shutting down",
                5,
            ))
        }
    };
    let (queue_wait, gpu, prepare, prepared) =
        (done.queue_wait, done.gpu, done.prepare, done.prepared);
    let completed = DepthMap::new(raw_keep.width, raw_keep.height, done.depth)
        .map_err(|e| ApiError::internal(e.to_string()))?;
    let dir = decoded.dir;
    let camera = decoded.camera;
    let parts = blocking(move || {
        let frame = Frame {
            rgb: &rgb_keep,
            raw: &raw_keep,
            completed: &completed,
            camera: camera.as_ref(),
            depth_scale,
        };
        reply::encode(&dir, &frame, outputs, format)
    })
    .await??;
    let mut response = reply::response(parts);
    let ms = |d: Duration| format!("{:.3}", d.as_secs_f64() * 1e3);
    let timing = format!(
        "decode;dur={}, queue;dur={}, prepare;dur={}, gpu;dur={}",
        ms(decode_time),
        ms(queue_wait),
        ms(prepare),
        ms(gpu)
    );
    let h = response.headers_mut();
    for (name, value) in [
        ("server-timing", timing),
        ("x-dcirnet-queue-ms", ms(queue_wait)),
        ("x-dcirnet-gpu-ms", ms(gpu)),
        ("x-dcirnet-prepare-ms", ms(prepare)),
        ("x-dcirnet-decode-ms", ms(decode_time)),
    ] {
        if let Ok(v) = HeaderValue::from_str(&value) {
            h.insert(name, v);
        }
    }
    state
        .metrics
        .frame(start.elapsed(), queue_wait, gpu, prepared);
    Ok(response)
}

/// Runs `f` on the blocking pool.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("a decoding task failed: {e}")))
}

/// The form's files decoded by the command line's readers.
fn decode(form: FrameForm, max_pixels: u64) -> Result<Decoded, ApiError> {
    let dir = BytesDir::new().map_err(|e| ApiError::internal(e.to_string()))?;
    let put = |slot: &str, name: &str, bytes: &[u8]| {
        dir.put(slot, name, bytes)
            .map_err(|e| ApiError::internal(e.to_string()))
    };
    let rgb_path = put("rgb", &form.rgb.name, &form.rgb.bytes)?;
    let depth_path = put("depth", &form.depth.name, &form.depth.bytes)?;
    for p in [&rgb_path, &depth_path] {
        dir.check_claimed_size(p, max_pixels).map_err(|e| match e {
            dcirnet::Error::File { ref reason, .. } if reason.contains("over the limit") => {
                ApiError::too_large(e.to_string())
            }
            other => ApiError::bad_request(other.to_string()),
        })?;
    }
    let options = DepthReadOptions {
        units_per_metre: form.depth_scale,
        ..Default::default()
    };
    let (rgb, raw) = dir
        .read_rgbd(&rgb_path, &depth_path, &options)
        .map_err(ApiError::from_input)?;
    let spec = match (&form.camera, &form.intrinsics) {
        (Some(k), _) => Some(CameraSpec::PerFrame(*k)),
        (None, Some(file)) => {
            let path = put("intrinsics", &file.name, &file.bytes)?;
            let k = Intrinsics::read(&path, TRANSCG_RESOLUTION)
                .map_err(|e| ApiError::bad_request(dir.client_error(e).to_string()))?;
            Some(CameraSpec::File {
                path,
                intrinsics: k,
            })
        }
        (None, None) => None,
    };
    let camera = match (form.outputs.points, spec) {
        (true, Some(s)) => Some(
            s.for_frame(rgb.width, rgb.height)
                .map_err(|e| ApiError::bad_request(e.to_string()))?,
        ),
        _ => None,
    };
    Ok(Decoded {
        dir,
        rgb,
        raw,
        camera,
    })
}

fn not_ready(health: &Health) -> ApiError {
    match health.report().state {
        State::Failed(msg) => ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "gpu_failed", msg),
        State::Starting(step) => {
            ApiError::unavailable("not_ready", format!("not ready yet: {step}"), 5)
        }
        State::Ready => ApiError::internal("ready"),
    }
}

async fn healthz(AxumState(state): AxumState<Arc<AppState>>) -> Response {
    let health = state.health.clone();
    let report = match tokio::task::spawn_blocking(move || health.report()).await {
        Ok(r) => r,
        Err(e) => return ApiError::internal(e.to_string()).into_response(),
    };
    let (status, body) = match &report.state {
        State::Ready => (StatusCode::OK, serde_json::json!({ "status": "ready" })),
        State::Starting(step) => (
            StatusCode::SERVICE_UNAVAILABLE,
            serde_json::json!({ "status": "starting", "step": step }),
        ),
        State::Failed(msg) => (
            StatusCode::SERVICE_UNAVAILABLE,
            serde_json::json!({ "status": "failed", "error": msg }),
        ),
    };
    let mut body = body;
    body["uptime_s"] = serde_json::json!((report.uptime_s * 10.0).round() / 10.0);
    if let Some(n) = report.kernels_compiled {
        body["kernels_compiled"] = serde_json::json!(n);
    }
    state.metrics.request("/healthz", status.as_u16());
    let mut r = (status, Json(body)).into_response();
    if status != StatusCode::OK {
        r.headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from(5));
    }
    r
}

async fn info(AxumState(state): AxumState<Arc<AppState>>) -> Response {
    let mut body = state.info.clone();
    if let Some(ctx) = state.health.context() {
        body["adapter"] = serde_json::json!(ctx.adapter_summary());
        body["kernel_profile"] = serde_json::json!(ctx.profile().to_string());
    }
    body["ready"] = serde_json::json!(state.health.is_ready());
    state.metrics.request("/v1/info", 200);
    Json(body).into_response()
}

async fn metrics(AxumState(state): AxumState<Arc<AppState>>, _headers: HeaderMap) -> Response {
    let text = state.metrics.render(&Gauges {
        queue_depth: state.worker.waiting(),
        in_flight: state.admitted.load(Ordering::SeqCst),
        ready: state.health.is_ready(),
    });
    state.metrics.request("/metrics", 200);
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        text,
    )
        .into_response()
}
