//! An open-loop HTTP load generator for `bench/load.py` (like wrk2): requests are scheduled
//! at a fixed rate over keep-alive connections, and each latency is measured from its
//! scheduled start, so a slow answer also delays (and is charged to) the requests queued
//! behind it. Only for 127.0.0.1; bounded in time.
//!
//! `SLAMBOARD_LOAD_URL=http://127.0.0.1:PORT/path SLAMBOARD_LOAD_RATE=2000 SLAMBOARD_LOAD_SECONDS=10 \
//!  SLAMBOARD_LOAD_CONNECTIONS=32 cargo bench -p slamboard-tests --bench http_load`

use std::time::{Duration, Instant};

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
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
            tasks.push(tokio::spawn(async move {
                let mut lat = Vec::new();
                let mut errors = 0usize;
                let mut next = start + interval.mul_f64(c as f64 / connections as f64);
                while next < end {
                    tokio::time::sleep_until(next).await;
                    let ok = match client.get(&url).send().await {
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
        "http_load: {} requests in {:.1} s = {:.0} req/s (target rate {rate:.0}), p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms, errors {errors}",
        l.len(),
        elapsed.as_secs_f64() - 0.1,
        l.len() as f64 / seconds,
        pct(0.5).as_secs_f64() * 1000.0,
        pct(0.99).as_secs_f64() * 1000.0,
        l.last().copied().unwrap_or_default().as_secs_f64() * 1000.0
    );
}
