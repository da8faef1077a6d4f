//! An open-loop HTTP load generator for `bench/load.py` (like wrk2): requests are scheduled
//! at a fixed rate over keep-alive connections, and each latency is measured from its
//! scheduled start, so a slow answer also delays (and is charged to) the requests queued
//! behind it. Only for 127.0.0.1; bounded in time.
//!
//! `SLAMBOARD_LOAD_URL=http://127.0.0.1:PORT/path SLAMBOARD_LOAD_RATE=2000 SLAMBOARD_LOAD_SECONDS=10 \
//!  SLAMBOARD_LOAD_CONNECTIONS=32 cargo bench -p slamboard-tests --bench http_load`
//!
//! `SLAMBOARD_LOAD_ACCEPT_ENCODING=gzip` sends that `Accept-Encoding` (as a browser does; the
//! body is read as it comes, not decoded); without it no `Accept-Encoding` is sent (identity).
//!
//! `SLAMBOARD_LOAD_PROBE_SECONDS=10 cargo bench -p slamboard-tests --bench http_load` instead
//! measures how often the machine itself stalls a running thread (see [`probe`]).

use std::time::{Duration, Instant};

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Time this thread spent waiting on the guest kernel's run queue (ns), from
/// `/proc/thread-self/schedstat`; `None` where the kernel does not expose it.
fn runqueue_wait_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().nth(1)?.parse().ok()
}

/// Gaps longer than 1 ms seen by one thread spinning on the clock for `seconds`, and the
/// thread's run-queue wait in the guest kernel over that time.
fn spin(seconds: f64) -> (Vec<Duration>, Option<u64>) {
    let wait0 = runqueue_wait_ns();
    let start = Instant::now();
    let (mut last, mut gaps) = (start, Vec::new());
    while last.duration_since(start).as_secs_f64() < seconds {
        let now = Instant::now();
        let gap = now.duration_since(last);
        if gap > Duration::from_millis(1) {
            gaps.push(gap);
        }
        last = now;
    }
    let wait = wait0
        .zip(runqueue_wait_ns())
        .map(|(a, b)| b.saturating_sub(a));
    (gaps, wait)
}

/// The machine check: one thread per core spins on the clock for `seconds` (the cores are
/// as busy as under load) and records every gap longer than 1 ms. A gap that the guest
/// kernel did not spend running something else (its run-queue wait stays near zero) is time
/// the host took the virtual CPU away: every request in flight then is late by that much,
/// whatever the server does.
fn probe(seconds: f64) {
    let cores = std::thread::available_parallelism().map_or(2, usize::from);
    let threads: Vec<_> = (0..cores)
        .map(|_| std::thread::spawn(move || spin(seconds)))
        .collect();
    for (core, t) in threads.into_iter().enumerate() {
        let (gaps, wait) = t.join().expect("probe thread");
        let over = |ms: u64| {
            gaps.iter()
                .filter(|g| **g > Duration::from_millis(ms))
                .count()
        };
        let total: Duration = gaps.iter().sum();
        // A request due at a moment more than 50 ms before a stall ends is at least 50 ms
        // late: when that is over 1 % of the time, no server can show a p99 under 50 ms here.
        let late: Duration = gaps
            .iter()
            .map(|g| g.saturating_sub(Duration::from_millis(50)))
            .sum();
        let wait = wait.map_or_else(
            || "unknown".to_owned(),
            |w| format!("{:.1} ms", w as f64 / 1e6),
        );
        println!(
            "http_load probe, spinning thread {} of {cores}, {seconds:.0} s: {} stalls > 1 ms, {} > 10 ms, {} > 50 ms, longest {:.1} ms, stalled {:.2} % of the time, more than 50 ms before a stall's end {:.2} % of the time; guest run-queue wait {wait}",
            core + 1,
            gaps.len(),
            over(10),
            over(50),
            gaps.iter().max().copied().unwrap_or_default().as_secs_f64() * 1000.0,
            total.as_secs_f64() / seconds * 100.0,
            late.as_secs_f64() / seconds * 100.0,
        );
    }
}

fn main() {
    if let Ok(s) = std::env::var("SLAMBOARD_LOAD_PROBE_SECONDS") {
        probe(s.parse::<f64>().unwrap_or(10.0).clamp(1.0, 60.0));
        return;
    }
    let Ok(url) = std::env::var("SLAMBOARD_LOAD_URL") else {
        println!("http_load: set SLAMBOARD_LOAD_URL (see bench/load.py); nothing to do");
        return;
    };
    assert!(
        url.starts_with("http://127.0.0.1:") || url.starts_with("http://localhost:"),
        "load only against 127.0.0.1"
    );
    let rate: f64 = env("SLAMBOARD_LOAD_RATE", 2000.0);
    let seconds = env::<f64>("SLAMBOARD_LOAD_SECONDS", 10.0).min(60.0);
    let connections: usize = env("SLAMBOARD_LOAD_CONNECTIONS", 32);
    let accept_encoding = std::env::var("SLAMBOARD_LOAD_ACCEPT_ENCODING").ok();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let (latencies, errors, elapsed) = rt.block_on(async move {
        let client = reqwest::Client::builder()
            .pool_max_idle_per_host(connections)
            .build()
            .expect("client");
        let interval = Duration::from_secs_f64(connections as f64 / rate);
        let start = tokio::time::Instant::now() + Duration::from_millis(100);
        let end = start + Duration::from_secs_f64(seconds);
        let mut tasks = Vec::new();
        for c in 0..connections {
            let (client, url) = (client.clone(), url.clone());
            let accept_encoding = accept_encoding.clone();
            tasks.push(tokio::spawn(async move {
                let mut lat = Vec::new();
                let mut errors = 0usize;
                let mut next = start + interval.mul_f64(c as f64 / connections as f64);
                while next < end {
                    tokio::time::sleep_until(next).await;
                    let mut request = client.get(&url);
                    if let Some(value) = &accept_encoding {
                        request = request.header("accept-encoding", value);
                    }
                    let ok = match request.send().await {
                        Ok(r) => r.status().is_success() && r.bytes().await.is_ok(),
                        Err(_) => false,
                    };
                    if !ok {
                        errors += 1;
                    }
                    lat.push(tokio::time::Instant::now().duration_since(next));
                    next += interval;
                }
                (lat, errors)
            }));
        }
        let t0 = Instant::now();
        let mut all = Vec::new();
        let mut errors = 0;
        for t in tasks {
            let (l, e) = t.await.expect("task");
            all.extend(l);
            errors += e;
        }
        (all, errors, t0.elapsed())
    });
    let mut l = latencies;
    l.sort();
    let pct = |q: f64| {
        l.get(((l.len() as f64 * q) as usize).min(l.len().saturating_sub(1)))
            .copied()
            .unwrap_or_default()
    };
    println!(
        "http_load: {} requests in {:.1} s = {:.0} req/s (target rate {rate:.0}), p50 {:.2} ms, p99 {:.2} ms, p99.9 {:.2} ms, max {:.2} ms, errors {errors}",
        l.len(),
        elapsed.as_secs_f64() - 0.1,
        l.len() as f64 / seconds,
        pct(0.5).as_secs_f64() * 1000.0,
        pct(0.99).as_secs_f64() * 1000.0,
        pct(0.999).as_secs_f64() * 1000.0,
        l.last().copied().unwrap_or_default().as_secs_f64() * 1000.0
    );
}
