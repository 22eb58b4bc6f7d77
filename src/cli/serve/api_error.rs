//! Errors as HTTP replies: a status, a kind (for `/metrics` and clients) and the one-line
//! message the command line would print, as JSON `{"error": MESSAGE, "kind": KIND}`.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use dcirnet::Error;

/// A failed request.
#[derive(Debug)]
pub struct ApiError {
    /// The HTTP status.
    pub status: StatusCode,
    /// A short snake_case word: bad_request, too_large, queue_full, timeout, not_ready,
    /// gpu_failed, shutting_down, internal.
    pub kind: &'static str,
    /// One line.
    pub message: String,
    /// Seconds for a `Retry-After` header.
    pub retry_after: Option<u32>,
}

impl ApiError {
    /// An error with this status, kind and message (made one line).
    pub fn new(status: StatusCode, kind: &'static str, message: impl Into<String>) -> Self {
        ApiError {
            status,
            kind,
            message: message.into().replace(['\n', '\r'], " "),
            retry_after: None,
        }
    }

    /// 400: the request itself is wrong.
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }

    /// 413: the body or the frame is too large.
    pub fn too_large(message: impl Into<String>) -> Self {
        Self::new(StatusCode::PAYLOAD_TOO_LARGE, "too_large", message)
    }

    /// 503 with `Retry-After`.
    pub fn unavailable(kind: &'static str, message: impl Into<String>, retry_after: u32) -> Self {
        let mut e = Self::new(StatusCode::SERVICE_UNAVAILABLE, kind, message);
        e.retry_after = Some(retry_after);
        e
    }

    /// A library error about the request's input: 413 for sizes the device cannot hold, 400
    /// for the rest. (GPU failures are not the request's fault: see [`ApiError::gpu_failed`].)
    pub fn from_input(e: Error) -> Self {
        match e {
            Error::TensorTooLarge { .. } | Error::TooManyWorkgroups { .. } => {
                Self::too_large(e.to_string())
            }
            other => Self::bad_request(other.to_string()),
        }
    }

    /// 503: the GPU failed; the server is stopping (a supervisor restarts it).
    pub fn gpu_failed(e: &Error) -> Self {
        Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "gpu_failed",
            format!("{e}; the server is stopping"),
        )
    }

    /// 500: a bug or an unexpected system failure.
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body =
            serde_json::json!({ "error": self.message, "kind": self.kind }).to_string() + "\n";
        let mut r = (
            self.status,
            [(header::CONTENT_TYPE, "application/json")],
            body,
        )
            .into_response();
        if let Some(s) = self.retry_after {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        r
    }
}
