//! The HTTP/1 accept loop: hyper's connection driver with the limits that `axum::serve`
//! lacks, so that idle or half-sent connections from anyone cannot use up the server's
//! file descriptors.
//!
//! Each connection is in one of three phases:
//! - **head**: waiting for a request head. Its whole head must arrive within
//!   `--header-read-timeout-s` of the connection's start, or of the first byte after an idle
//!   spell (a slow sender gains nothing by trickling bytes);
//! - **busy**: a request is being answered; the body and request timeouts of the router
//!   apply, not these;
//! - **idle**: a kept-alive connection between requests; closed after `--idle-timeout-s`
//!   without a byte read or written.
//!
//! At most `--http-max-connections` are open. A connection accepted at the cap closes the
//! least recently active connection that is not busy (idle or half-sent: nothing is lost, a
//! client retries); when every one is busy, the new connection is closed instead. Timeouts
//! and evictions are counted in `slamboard_http_connections_closed_total{reason}`.
//! hyper's own header timeout is off: it would also bound idle keep-alive spells.

use std::collections::HashMap;
use std::future::{Future, poll_fn};
use std::net::SocketAddr;
use std::pin::{Pin, pin};
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use axum::extract::ConnectInfo;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower::ServiceExt;

use crate::metrics::Metrics;

/// The connection limits of `serve`.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Longest time for a request head to arrive.
    pub header_read: Duration,
    /// Longest quiet spell of a kept-alive connection between requests.
    pub idle: Duration,
    /// Most open connections.
    pub max_connections: usize,
}

const HEAD: u8 = 0;
const BUSY: u8 = 1;
const IDLE: u8 = 2;

/// Why a connection was closed by the server (the metric's `reason` label).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Closed {
    HeaderTimeout,
    IdleTimeout,
    Evicted,
    Refused,
    /// A request hyper could not read (answered 400 or 431 before the app).
    BadRequest,
}

impl Closed {
    const fn as_str(self) -> &'static str {
        match self {
            Self::HeaderTimeout => "header_timeout",
            Self::IdleTimeout => "idle_timeout",
            Self::Evicted => "evicted",
            Self::Refused => "refused",
            Self::BadRequest => "bad_request",
        }
    }
}

/// One connection's phase, shared by its byte counter, its request handler and the registry.
#[derive(Debug)]
struct Conn {
    phase: AtomicU8,
    /// Milliseconds since the registry's start: when the head phase began, or the last byte
    /// of an idle connection.
    since: AtomicU64,
    evict: CancellationToken,
}

impl Conn {
    fn enter(&self, phase: u8, now: u64) {
        self.since.store(now, Ordering::Relaxed);
        self.phase.store(phase, Ordering::Relaxed);
    }

    fn bytes_moved(&self, read: bool, now: u64) {
        match self.phase.load(Ordering::Relaxed) {
            IDLE if read => self.enter(HEAD, now),
            IDLE => self.since.store(now, Ordering::Relaxed),
            _ => {}
        }
    }

    /// When the current phase runs out (`None` while busy) and what closing then means.
    fn deadline(&self, limits: Limits) -> Option<(u64, Closed)> {
        let since = self.since.load(Ordering::Relaxed);
        match self.phase.load(Ordering::Relaxed) {
            HEAD => Some((since + millis(limits.header_read), Closed::HeaderTimeout)),
            IDLE => Some((since + millis(limits.idle), Closed::IdleTimeout)),
            _ => None,
        }
    }
}

fn millis(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

/// The open connections.
#[derive(Debug)]
struct Registry {
    start: Instant,
    limits: Limits,
    conns: Mutex<HashMap<u64, Arc<Conn>>>,
    next_id: AtomicU64,
}

impl Registry {
    fn now(&self) -> u64 {
        millis(self.start.elapsed())
    }

    fn instant(&self, ms: u64) -> Instant {
        self.start + Duration::from_millis(ms)
    }

    /// Registers a new connection, making room at the cap; `Err` when every open connection
    /// is busy.
    fn admit(&self, metrics: &Metrics) -> Result<(u64, Arc<Conn>), Closed> {
        let mut conns = self.conns.lock().unwrap_or_else(PoisonError::into_inner);
        if conns.len() >= self.limits.max_connections {
            let victim = conns
                .iter()
                .filter(|(_, c)| c.phase.load(Ordering::Relaxed) != BUSY)
                .min_by_key(|(_, c)| c.since.load(Ordering::Relaxed))
                .map(|(id, _)| *id);
            let Some(victim) = victim.and_then(|id| conns.remove(&id)) else {
                metrics.connection_closed(Closed::Refused.as_str());
                return Err(Closed::Refused);
            };
            victim.evict.cancel();
            metrics.connection_closed(Closed::Evicted.as_str());
        }
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let conn = Arc::new(Conn {
            phase: AtomicU8::new(HEAD),
            since: AtomicU64::new(self.now()),
            evict: CancellationToken::new(),
        });
        conns.insert(id, Arc::clone(&conn));
        metrics.connections_open(conns.len());
        Ok((id, conn))
    }

    fn remove(&self, id: u64, metrics: &Metrics) {
        let mut conns = self.conns.lock().unwrap_or_else(PoisonError::into_inner);
        conns.remove(&id);
        metrics.connections_open(conns.len());
    }
}

/// A TCP stream that tells its connection's phase when bytes move.
struct Watched {
    inner: TcpStream,
    conn: Arc<Conn>,
    registry: Arc<Registry>,
}

impl AsyncRead for Watched {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let polled = Pin::new(&mut self.inner).poll_read(cx, buf);
        if buf.filled().len() > before {
            self.conn.bytes_moved(true, self.registry.now());
        }
        polled
    }
}

impl AsyncWrite for Watched {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let polled = Pin::new(&mut self.inner).poll_write(cx, buf);
        if matches!(polled, Poll::Ready(Ok(n)) if n > 0) {
            self.conn.bytes_moved(false, self.registry.now());
        }
        polled
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let polled = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        if matches!(polled, Poll::Ready(Ok(n)) if n > 0) {
            self.conn.bytes_moved(false, self.registry.now());
        }
        polled
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Pending connections the kernel queues before `accept` (the standard library's 128
/// overflows within milliseconds under a burst of connects, and each dropped SYN costs the
/// client a 1 s retransmission; Linux caps it at `net.core.somaxconn`).
const BACKLOG: u32 = 4096;

/// Listens on `addr` (`host:port`; the first address it resolves to) with a deep backlog.
///
/// # Errors
/// When the address does not resolve or cannot be bound.
pub async fn bind(addr: &str) -> std::io::Result<TcpListener> {
    let mut last = None;
    for addr in tokio::net::lookup_host(addr).await? {
        let socket = if addr.is_ipv4() {
            tokio::net::TcpSocket::new_v4()?
        } else {
            tokio::net::TcpSocket::new_v6()?
        };
        #[cfg(unix)]
        socket.set_reuseaddr(true)?;
        match socket.bind(addr) {
            Ok(()) => return socket.listen(BACKLOG),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::AddrNotAvailable,
            "no address to listen on",
        )
    }))
}

/// Serves `app` on `listener` until `shutdown` is cancelled; then stops accepting, lets
/// every connection finish its request (idle ones close at once) and returns when all are
/// closed.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: Limits,
    metrics: Arc<Metrics>,
    shutdown: CancellationToken,
) {
    let registry = Arc::new(Registry {
        start: Instant::now(),
        limits,
        conns: Mutex::new(HashMap::new()),
        next_id: AtomicU64::new(0),
    });
    let tracker = TaskTracker::new();
    loop {
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = shutdown.cancelled() => break,
        };
        let (stream, peer) = match accepted {
            Ok(pair) => pair,
            Err(e) => {
                // Out of descriptors or a connection reset before accept: keep serving.
                tracing::warn!(error = %e, "accept failed");
                if !is_connection_error(&e) {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
                continue;
            }
        };
        let Ok((id, conn)) = registry.admit(&metrics) else {
            tracing::debug!(%peer, "connection refused: every connection is busy");
            continue;
        };
        let _ = stream.set_nodelay(true);
        let io = Watched {
            inner: stream,
            conn: Arc::clone(&conn),
            registry: Arc::clone(&registry),
        };
        let served = serve_connection(
            io,
            peer,
            app.clone(),
            Arc::clone(&conn),
            Arc::clone(&registry),
            Arc::clone(&metrics),
            shutdown.clone(),
        );
        let registry = Arc::clone(&registry);
        let metrics = Arc::clone(&metrics);
        tracker.spawn(async move {
            served.await;
            registry.remove(id, &metrics);
        });
    }
    drop(listener);
    tracker.close();
    tracker.wait().await;
}

fn is_connection_error(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::{ConnectionAborted, ConnectionRefused, ConnectionReset};
    matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    )
}

/// Drives one connection until it ends, times out, is evicted, or has shut down gracefully.
async fn serve_connection(
    io: Watched,
    peer: SocketAddr,
    app: Router,
    conn: Arc<Conn>,
    registry: Arc<Registry>,
    metrics: Arc<Metrics>,
    shutdown: CancellationToken,
) {
    let handler = {
        let conn = Arc::clone(&conn);
        let registry = Arc::clone(&registry);
        hyper::service::service_fn(move |mut req: hyper::Request<Incoming>| {
            conn.enter(BUSY, registry.now());
            req.extensions_mut().insert(ConnectInfo(peer));
            let answered = app.clone().oneshot(req);
            let conn = Arc::clone(&conn);
            let registry = Arc::clone(&registry);
            async move {
                let response = answered.await;
                conn.enter(IDLE, registry.now());
                response
            }
        })
    };
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(None);
    let mut connection = pin!(http.serve_connection(TokioIo::new(io), handler));
    let mut evicted = pin!(conn.evict.cancelled());
    let mut stopping = pin!(shutdown.cancelled());
    let mut draining = false;
    let mut timer = pin!(tokio::time::sleep_until(registry.instant(0)));
    let closed = poll_fn(|cx| {
        if let Poll::Ready(done) = connection.as_mut().poll(cx) {
            return Poll::Ready(match done {
                // A request hyper could not read (a bad request line, headers too large):
                // answered 400 or 431 by hyper, before the app; counted here.
                Err(e) if e.is_parse() || e.is_parse_too_large() => {
                    // Not logged above debug: anyone can send these, as fast as they like.
                    tracing::debug!(%peer, error = %e, "request refused: it could not be read");
                    Some(Closed::BadRequest)
                }
                Err(e) => {
                    tracing::debug!(%peer, error = %e, "connection ended with an error");
                    None
                }
                Ok(()) => None,
            });
        }
        if evicted.as_mut().poll(cx).is_ready() {
            return Poll::Ready(Some(Closed::Evicted));
        }
        if !draining && stopping.as_mut().poll(cx).is_ready() {
            draining = true;
            connection.as_mut().graceful_shutdown();
            cx.waker().wake_by_ref();
        }
        // The phase may have changed while the connection was polled: re-arm the timer.
        if let Some((at, reason)) = conn.deadline(registry.limits) {
            if registry.now() >= at {
                return Poll::Ready(Some(reason));
            }
            let at = registry.instant(at);
            if timer.deadline() != at {
                timer.as_mut().reset(at);
            }
            if timer.as_mut().poll(cx).is_ready() {
                cx.waker().wake_by_ref();
            }
        }
        Poll::Pending
    })
    .await;
    if let Some(reason) = closed {
        if reason != Closed::Evicted {
            metrics.connection_closed(reason.as_str());
        }
        tracing::debug!(%peer, reason = reason.as_str(), "connection closed");
    }
}
