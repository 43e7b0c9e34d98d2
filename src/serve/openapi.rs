//! The OpenAPI 3 description of the API (hand-written, `openapi.json` beside this file; the
//! HTTP tests validate responses against it).

use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};

/// The spec, as served.
pub const SPEC: &str = include_str!("openapi.json");

/// `GET /api/openapi.json`.
pub(crate) async fn spec() -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        SPEC,
    )
        .into_response()
}
