//! The accept loop and the hardening layers on real sockets on 127.0.0.1:0: slow heads and
//! bodies cut off, oversized heads and axum's bare rejections answered with the error body,
//! TLS with a certificate made here, graceful shutdown.

#![allow(clippy::unwrap_used, missing_docs)]

use std::io::{Read as _, Write as _};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use axum::routing::{get, post};
use axum::Router;
use net::{Limits, Serve};
use serde_json::Value;

fn app() -> Router {
    Router::new()
        .route("/", get(|| async { "hello" }))
        .route("/echo", post(|body: String| async move { body }))
        .route(
            "/item/{name}",
            get(|axum::extract::Path(name): axum::extract::Path<String>| async move { name }),
        )
        .route(
            "/slow",
            get(|| async {
                tokio::time::sleep(Duration::from_millis(800)).await;
                "done"
            }),
        )
}

struct Server {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

async fn start(config: Serve, limits: Limits) -> Server {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(net::serve(
        listener,
        net::harden(app(), limits),
        config,
        async move {
            let _ = rx.await;
        },
    ));
    Server {
        addr,
        stop: Some(tx),
        task,
    }
}

/// Sends `head` (and `body` a byte at a time every `gap`), reads to the end; the status
/// and body text, or `None` when the server closed without an answer.
fn raw(addr: SocketAddr, head: &str, body: &[u8], gap: Duration) -> Option<(u16, String)> {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    s.write_all(head.as_bytes()).unwrap();
    for b in body {
        std::thread::sleep(gap);
        if s.write_all(&[*b]).is_err() {
            break;
        }
    }
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text.split_whitespace().nth(1)?.parse().ok()?;
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("").to_owned();
    Some((status, body))
}

fn error_code(body: &str) -> String {
    let v: Value = serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body:?}"));
    v["error"]["code"].as_str().unwrap().to_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_head_is_cut_off() {
    let config = Serve {
        header_timeout: Duration::from_millis(300),
        ..Serve::default()
    };
    let s = start(config, Limits::default()).await;
    let addr = s.addr;
    let t0 = Instant::now();
    // Half a head, then silence: the server closes within its header timeout.
    let r = tokio::task::spawn_blocking(move || {
        raw(addr, "GET / HTTP/1.1\r\nhost: x\r\n", b"", Duration::ZERO)
    })
    .await
    .unwrap();
    let took = t0.elapsed();
    assert!(took < Duration::from_secs(5), "closed after {took:?}");
    if let Some((status, _)) = r {
        assert_eq!(status, 408);
    }
    // A whole head in time is served.
    let r = tokio::task::spawn_blocking(move || {
        raw(
            addr,
            "GET / HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n",
            b"",
            Duration::ZERO,
        )
    })
    .await
    .unwrap();
    assert_eq!(r.unwrap(), (200, "hello".to_owned()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_body_gets_408_with_the_error_body() {
    let limits = Limits {
        body_deadline: Duration::from_millis(400),
        ..Limits::default()
    };
    let s = start(Serve::default(), limits).await;
    let addr = s.addr;
    let t0 = Instant::now();
    let (status, body) = tokio::task::spawn_blocking(move || {
        raw(
            addr,
            "POST /echo HTTP/1.1\r\nhost: x\r\ncontent-length: 40\r\ncontent-type: text/plain\r\n\r\n",
            &[b'a'; 40],
            Duration::from_millis(100),
        )
    })
    .await
    .unwrap()
    .expect("an answer");
    assert_eq!(status, 408, "{body}");
    assert_eq!(error_code(&body), "timeout");
    assert!(body.contains("body deadline"), "{body}");
    assert!(t0.elapsed() < Duration::from_secs(3), "{:?}", t0.elapsed());
    // A body in time is read.
    let (status, body) = tokio::task::spawn_blocking(move || {
        raw(
            addr,
            "POST /echo HTTP/1.1\r\nhost: x\r\ncontent-length: 3\r\nconnection: close\r\n\r\nabc",
            b"",
            Duration::ZERO,
        )
    })
    .await
    .unwrap()
    .unwrap();
    assert_eq!((status, body.as_str()), (200, "abc"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_rejection_carries_the_error_body() {
    let s = start(Serve::default(), Limits::default()).await;
    let addr = s.addr;
    let cases: Vec<(String, u16, &str)> = vec![
        // axum's own 404 and 405 (no fallback here) are empty or plain text.
        ("GET /nowhere HTTP/1.1\r\n".into(), 404, "not_found"),
        ("DELETE / HTTP/1.1\r\n".into(), 405, "invalid_request"),
        // A path segment that is not UTF-8 once decoded: axum's Path rejection.
        (
            "GET /item/%FF%FE HTTP/1.1\r\n".into(),
            400,
            "invalid_request",
        ),
        (
            format!("GET /{} HTTP/1.1\r\n", "a".repeat(9000)),
            414,
            "too_large",
        ),
        (
            format!(
                "GET / HTTP/1.1\r\n{}",
                (0..120)
                    .map(|i| format!("x-h{i}: v\r\n"))
                    .collect::<String>()
            ),
            431,
            "too_large",
        ),
        (
            format!("GET / HTTP/1.1\r\nx-big: {}\r\n", "b".repeat(40_000)),
            431,
            "too_large",
        ),
    ];
    for (start_of_head, want, code) in cases {
        let head = format!("{start_of_head}host: x\r\nconnection: close\r\n\r\n");
        let (status, body) =
            tokio::task::spawn_blocking(move || raw(addr, &head, b"", Duration::ZERO))
                .await
                .unwrap()
                .expect("an answer");
        assert_eq!(status, want, "{body}");
        assert_eq!(error_code(&body), code, "{body}");
    }
}

fn certificate(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let made =
        rcgen::generate_simple_self_signed(vec!["localhost".to_owned(), "127.0.0.1".to_owned()])
            .unwrap();
    let cert = dir.join("cert.pem");
    let key = dir.join("key.pem");
    std::fs::write(&cert, made.cert.pem()).unwrap();
    std::fs::write(&key, made.key_pair.serialize_pem()).unwrap();
    (cert, key)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_a_certificate_made_here() {
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = certificate(dir.path());
    let tls = net::tls::from_flags(Some(&cert), Some(&key)).unwrap();
    let config = Serve {
        tls,
        ..Serve::default()
    };
    assert_eq!(config.scheme(), "https");
    let s = start(config, Limits::default()).await;
    let https = format!("https://127.0.0.1:{}", s.addr.port());
    let client = net::tls::client_builder(Some(&cert))
        .unwrap()
        .build()
        .unwrap();
    let r = client.get(format!("{https}/")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.text().await.unwrap(), "hello");
    // Without the CA the certificate is not trusted.
    let untrusting = net::tls::client_builder(None).unwrap().build().unwrap();
    let e = untrusting
        .get(format!("{https}/"))
        .send()
        .await
        .unwrap_err();
    assert!(e.is_connect(), "{e:?}");
    // Plain HTTP to the TLS port gets no answer.
    let plain = reqwest::Client::new();
    assert!(plain
        .get(format!("http://127.0.0.1:{}/", s.addr.port()))
        .send()
        .await
        .is_err());
    // A client that never starts its handshake does not hold the server up.
    let _idle = TcpStream::connect(s.addr).unwrap();
    let r = client.get(format!("{https}/")).send().await.unwrap();
    assert_eq!(r.status(), 200);
}

#[test]
fn tls_flags_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let (cert, key) = certificate(dir.path());
    let e = net::tls::from_flags(Some(&cert), None).unwrap_err();
    assert!(e.to_string().contains("--tls-key"), "{e}");
    let e = net::tls::from_flags(None, Some(&key)).unwrap_err();
    assert!(e.to_string().contains("--tls-cert"), "{e}");
    // The key where the certificate should be, and a missing file: named.
    let e = net::tls::from_flags(Some(&key), Some(&key)).unwrap_err();
    assert!(e.to_string().contains("--tls-cert"), "{e}");
    let missing = dir.path().join("missing.pem");
    let e = net::tls::from_flags(Some(&cert), Some(&missing)).unwrap_err();
    assert!(e.to_string().contains("missing.pem"), "{e}");
    let e = net::tls::client_builder(Some(&key)).unwrap_err();
    assert!(e.to_string().contains("--ca-cert"), "{e}");
    assert!(net::tls::from_flags(None, None).unwrap().is_none());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_lets_the_request_in_flight_finish() {
    let mut s = start(Serve::default(), Limits::default()).await;
    let url = format!("http://{}/slow", s.addr);
    let pending = tokio::spawn(async move { reqwest::get(url).await?.text().await });
    tokio::time::sleep(Duration::from_millis(200)).await;
    let _ = s.stop.take().unwrap().send(());
    assert_eq!(pending.await.unwrap().unwrap(), "done");
    tokio::time::timeout(Duration::from_secs(5), s.task)
        .await
        .expect("serve returns once the connection is done")
        .unwrap()
        .unwrap();
    // No longer accepting.
    assert!(TcpStream::connect(s.addr).is_err());
}
