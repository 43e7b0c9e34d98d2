//! The map page and its assets, embedded in the binary (MapLibre GL JS is vendored under
//! `web/vendor/`, BSD-3-Clause, licence alongside).
//!
//! The MapLibre script is stored gzipped (`maplibre-gl.js.gz`, 276 kB instead of 1.06 MB, in
//! the repository and in the binary): it is sent as is with `Content-Encoding: gzip` to clients
//! that accept gzip (every browser), and inflated for the others.

use std::io::Read as _;

use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, Response};

use super::api::ApiError;

const INDEX: &str = include_str!("../../web/index.html");

/// `(name, content type, bytes)` of every asset under `/assets/`.
const ASSETS: &[(&str, &str, &[u8])] = &[
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/app.js"),
    ),
    (
        "app.css",
        "text/css; charset=utf-8",
        include_bytes!("../../web/app.css"),
    ),
    (
        "maplibre-gl.css",
        "text/css; charset=utf-8",
        include_bytes!("../../web/vendor/maplibre-gl.css"),
    ),
    (
        "maplibre-gl-LICENSE.txt",
        "text/plain; charset=utf-8",
        include_bytes!("../../web/vendor/maplibre-gl-LICENSE.txt"),
    ),
];

/// `(name, content type, gzip bytes)` of the assets stored compressed.
const GZIPPED_ASSETS: &[(&str, &str, &[u8])] = &[(
    "maplibre-gl.js",
    "text/javascript; charset=utf-8",
    include_bytes!("../../web/vendor/maplibre-gl.js.gz"),
)];

/// Whether the `Accept-Encoding` header lists gzip with a non-zero quality.
fn accepts_gzip(headers: &HeaderMap) -> bool {
    headers
        .get_all(header::ACCEPT_ENCODING)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|item| {
            let mut parts = item.split(';');
            let coding = parts.next().unwrap_or("").trim();
            let q0 = parts.any(|p| {
                p.trim()
                    .strip_prefix("q=")
                    .and_then(|q| q.trim().parse::<f64>().ok())
                    == Some(0.0)
            });
            (coding.eq_ignore_ascii_case("gzip") || coding == "*") && !q0
        })
}

/// `GET /`: the page.
pub(crate) async fn index() -> Response {
    let mut h = HeaderMap::new();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/html; charset=utf-8"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    (h, INDEX).into_response()
}

/// `GET /favicon.ico`: none (204), so browsers log no error.
pub(crate) async fn favicon() -> axum::http::StatusCode {
    axum::http::StatusCode::NO_CONTENT
}

/// `GET /assets/{file}`.
pub(crate) async fn asset(
    Path(file): Path<String>,
    request: HeaderMap,
) -> Result<Response, ApiError> {
    let mut h = HeaderMap::new();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if let Some((_, ctype, gz)) = GZIPPED_ASSETS.iter().find(|(n, _, _)| *n == file) {
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static(ctype));
        h.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
        if accepts_gzip(&request) {
            h.insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
            return Ok((h, *gz).into_response());
        }
        let mut plain = Vec::new();
        flate2::read::GzDecoder::new(*gz)
            .read_to_end(&mut plain)
            .map_err(|e| ApiError::internal(format!("embedded asset {file}: {e}")))?;
        return Ok((h, plain).into_response());
    }
    let (_, ctype, body) = ASSETS
        .iter()
        .find(|(n, _, _)| *n == file)
        .ok_or_else(|| ApiError::not_found(format!("no such asset: {file}")))?;
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(ctype));
    Ok((h, *body).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gzip_is_sent_only_to_clients_that_accept_it() {
        let with = |v: &'static str| {
            let mut h = HeaderMap::new();
            h.insert(header::ACCEPT_ENCODING, HeaderValue::from_static(v));
            accepts_gzip(&h)
        };
        assert!(with("gzip, deflate, br"));
        assert!(with("br;q=1.0, GZIP;q=0.5"));
        assert!(with("*"));
        assert!(!with("br"));
        assert!(!with("gzip;q=0"));
        assert!(!accepts_gzip(&HeaderMap::new()));
    }

    #[test]
    fn the_embedded_gzip_inflates_to_the_script() {
        let (_, _, gz) = GZIPPED_ASSETS[0];
        let mut plain = Vec::new();
        flate2::read::GzDecoder::new(gz)
            .read_to_end(&mut plain)
            .unwrap();
        assert!(plain.len() > 1_000_000);
        assert!(String::from_utf8_lossy(&plain[..2000]).contains("maplibre"));
    }
}
