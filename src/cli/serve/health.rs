//! The server's readiness, for `GET /healthz`: starting (with the current step and how many
//! kernels are compiled so far), ready, or failed (the GPU failed; the server is stopping).

use dcirnet::{Error, GpuContext};
use std::sync::Mutex;
use std::time::Instant;

/// Where the server stands.
#[derive(Clone, Debug, PartialEq)]
pub enum State {
    /// Warming up: what it is doing now.
    Starting(String),
    /// The model is loaded, its kernels compiled, the warm-up frame ran.
    Ready,
    /// The GPU failed with this message.
    Failed(String),
}

/// Shared between the worker (which writes it) and the routes (which read it).
pub struct Health {
    started: Instant,
    inner: Mutex<(State, Option<GpuContext>)>,
}

impl Default for Health {
    fn default() -> Self {
        Health {
            started: Instant::now(),
            inner: Mutex::new((State::Starting("loading".into()), None)),
        }
    }
}

/// A snapshot for a reply.
pub struct Report {
    /// The state.
    pub state: State,
    /// Seconds since the server started.
    pub uptime_s: f64,
    /// Kernels (compute pipelines) built so far, once the context exists.
    pub kernels_compiled: Option<usize>,
}

impl Health {
    fn set(&self, state: State) {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).0 = state;
    }

    /// A new warm-up step.
    pub fn step(&self, what: &str) {
        eprintln!("dcirnet serve: {what}");
        self.set(State::Starting(what.into()));
    }

    /// The context whose pipeline count is the warm-up's progress.
    pub fn set_context(&self, ctx: &GpuContext) {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).1 = Some(ctx.clone());
    }

    /// The context, once created.
    pub fn context(&self) -> Option<GpuContext> {
        self.inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .1
            .clone()
    }

    /// Ready to serve.
    pub fn ready(&self) {
        eprintln!(
            "dcirnet serve: ready ({:.1} s after start)",
            self.started.elapsed().as_secs_f64()
        );
        self.set(State::Ready);
    }

    /// The GPU failed.
    pub fn fail(&self, e: &Error) {
        let msg = e.to_string().replace(['\n', '\r'], " ");
        self.set(State::Failed(msg));
    }

    /// Whether requests can be served now.
    pub fn is_ready(&self) -> bool {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).0 == State::Ready
    }

    /// The current state (the pipeline count may wait for a kernel being compiled: call it
    /// off the async runtime).
    pub fn report(&self) -> Report {
        let (state, ctx) = self.inner.lock().unwrap_or_else(|p| p.into_inner()).clone();
        Report {
            state,
            uptime_s: self.started.elapsed().as_secs_f64(),
            kernels_compiled: ctx.map(|c| c.pipelines().len()),
        }
    }
}
