//! Admission control: the plan gate (bounded concurrency + bounded queue) and a per-client
//! token-bucket rate limit.

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::extract::{ConnectInfo, Request, State};
use axum::middleware::Next;
use axum::response::Response;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::AppState;
use super::api::ApiError;

/// At most `slots` plans run; at most `queue` more wait; the rest are refused.
pub(crate) struct PlanGate {
    sem: Arc<Semaphore>,
    admitted: Arc<AtomicUsize>,
    capacity: usize,
}

/// A running (or waiting) plan's place; frees it on drop.
pub(crate) struct Ticket {
    _permit: OwnedSemaphorePermit,
    admitted: Arc<AtomicUsize>,
}

impl Drop for Ticket {
    fn drop(&mut self) {
        self.admitted.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Undoes an admission count when dropped while armed.
struct Admission(Option<Arc<AtomicUsize>>);

impl Drop for Admission {
    fn drop(&mut self) {
        if let Some(a) = self.0.take() {
            a.fetch_sub(1, Ordering::AcqRel);
        }
    }
}

impl PlanGate {
    pub(crate) fn new(slots: usize, queue: usize) -> Self {
        Self {
            sem: Arc::new(Semaphore::new(slots)),
            admitted: Arc::new(AtomicUsize::new(0)),
            capacity: slots + queue,
        }
    }

    /// Plans running or waiting.
    pub(crate) fn in_flight(&self) -> usize {
        self.admitted.load(Ordering::Acquire)
    }

    /// Waits for a slot, or refuses at once (503) when slots and queue are full.
    pub(crate) async fn enter(&self) -> Result<Ticket, ApiError> {
        let prev = self.admitted.fetch_add(1, Ordering::AcqRel);
        // Undo the count if we return early or the request is dropped while queued.
        let mut guard = Admission(Some(self.admitted.clone()));
        if prev >= self.capacity {
            return Err(ApiError::busy(
                format!(
                    "the server is busy: {} plans running or queued (limit {}); retry shortly",
                    prev, self.capacity
                ),
                1,
            ));
        }
        let permit = self
            .sem
            .clone()
            .acquire_owned()
            .await
            .map_err(|_| ApiError::busy("the server is shutting down".into(), 5))?;
        guard.0 = None;
        Ok(Ticket {
            _permit: permit,
            admitted: self.admitted.clone(),
        })
    }
}

/// Token buckets per client address (bounded table; full buckets are dropped first).
pub(crate) struct RateLimiter {
    per_s: f64,
    burst: f64,
    buckets: Mutex<HashMap<IpAddr, (f64, Instant)>>,
}

const MAX_CLIENTS: usize = 4096;

impl RateLimiter {
    pub(crate) fn new(per_s: f64, burst: f64) -> Self {
        Self {
            per_s,
            burst,
            buckets: Mutex::new(HashMap::new()),
        }
    }

    /// Takes one token for `ip`; `Err(seconds to wait)` when none is left.
    pub(crate) fn take(&self, ip: IpAddr) -> Result<(), u64> {
        if self.per_s <= 0.0 {
            return Ok(());
        }
        let now = Instant::now();
        let Ok(mut b) = self.buckets.lock() else {
            return Ok(());
        };
        if b.len() >= MAX_CLIENTS && !b.contains_key(&ip) {
            let (per_s, burst) = (self.per_s, self.burst);
            b.retain(|_, (tokens, t)| {
                *tokens + per_s * now.duration_since(*t).as_secs_f64() < burst
            });
            if b.len() >= MAX_CLIENTS {
                b.clear();
            }
        }
        let (tokens, t) = b.entry(ip).or_insert((self.burst, now));
        *tokens = (*tokens + self.per_s * now.duration_since(*t).as_secs_f64()).min(self.burst);
        *t = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            Ok(())
        } else {
            Err(((1.0 - *tokens) / self.per_s).ceil().max(1.0) as u64)
        }
    }
}

/// Middleware: 429 with `Retry-After` when the client's bucket is empty.
pub(crate) async fn rate_limit(
    State(state): State<Arc<AppState>>,
    ConnectInfo(addr): ConnectInfo<SocketAddr>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    state.rate.take(addr.ip()).map_err(|wait| {
        ApiError::rate_limited(
            format!("too many requests from {}; retry in {wait} s", addr.ip()),
            wait,
        )
    })?;
    Ok(next.run(req).await)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_refills_and_refuses() {
        let r = RateLimiter::new(1.0, 3.0);
        let ip: IpAddr = [127, 0, 0, 1].into();
        for _ in 0..3 {
            assert!(r.take(ip).is_ok());
        }
        assert_eq!(r.take(ip), Err(1));
        let other: IpAddr = [127, 0, 0, 2].into();
        assert!(r.take(other).is_ok());
        assert!(RateLimiter::new(0.0, 1.0).take(ip).is_ok());
    }

    #[tokio::test(flavor = "current_thread")]
    async fn gate_bounds_running_and_waiting() {
        let g = Arc::new(PlanGate::new(1, 1));
        let a = g.enter().await.unwrap();
        assert_eq!(g.in_flight(), 1);
        // A second waits for the slot; a third is refused at once.
        let g2 = g.clone();
        let waiting = tokio::spawn(async move { g2.enter().await.map(|_| ()) });
        while g.in_flight() < 2 {
            tokio::task::yield_now().await;
        }
        let e = g.enter().await.err().expect("refused");
        assert_eq!(e.status.as_u16(), 503);
        assert_eq!(g.in_flight(), 2, "a refusal leaves no count behind");
        drop(a);
        waiting.await.unwrap().unwrap();
        assert_eq!(g.in_flight(), 0);
    }
}
