//! The LLM client against a small chat-completions server on 127.0.0.1 that plays scripted
//! replies: valid, not JSON, truncated, slow, rate-limited, server errors, client errors.

#[path = "support/http.rs"]
mod http;
use mirl_lang::llm::{LlmClient, LlmConfig, LlmError, LlmMode, Message};
use mirl_lang::replies::parse_mask_reply;
use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What the server does with one request.
#[derive(Clone, Debug)]
enum Play {
    /// 200 with a completion whose content is this.
    Reply(&'static str),
    /// 200 with a body that is not JSON.
    NotJson,
    /// Announces a longer body than it sends, then closes.
    Truncated,
    /// Waits this long, then replies.
    Slow(u64, &'static str),
    /// This status, with an optional Retry-After (seconds).
    Status(u16, Option<u32>),
}

struct Server {
    url: String,
    requests: Arc<Mutex<Vec<serde_json::Value>>>,
}

fn completion(content: &str) -> String {
    serde_json::json!({
        "id": "x", "object": "chat.completion",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]
    })
    .to_string()
}

fn respond(stream: &mut TcpStream, status: u16, extra: &str, body: &str) {
    let _ = write!(
        stream,
        "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n{extra}\r\n{body}",
        body.len()
    );
}

/// Serves `script` in order (the last entry repeats).
fn serve(script: Vec<Play>) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let requests = Arc::new(Mutex::new(Vec::new()));
    let seen = requests.clone();
    std::thread::spawn(move || {
        for (i, stream) in listener.incoming().enumerate() {
            let Ok(mut stream) = stream else { continue };
            let Some(body) = http::read_request_body(&stream) else {
                continue;
            };
            seen.lock()
                .unwrap()
                .push(serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null));
            let play = script[i.min(script.len() - 1)].clone();
            std::thread::spawn(move || match play {
                Play::Reply(c) => respond(&mut stream, 200, "", &completion(c)),
                Play::NotJson => respond(&mut stream, 200, "", "<html>bad gateway</html>"),
                Play::Truncated => {
                    let full = completion("{\"table\": [1]}");
                    let _ = write!(
                        stream,
                        "HTTP/1.1 200 OK\r\nContent-Length: {}\r\n\r\n{}",
                        full.len(),
                        &full[..20]
                    );
                }
                Play::Slow(ms, c) => {
                    std::thread::sleep(Duration::from_millis(ms));
                    respond(&mut stream, 200, "", &completion(c));
                }
                Play::Status(s, after) => {
                    let extra = after.map_or(String::new(), |a| format!("Retry-After: {a}\r\n"));
                    respond(&mut stream, s, &extra, "{\"error\": {\"message\": \"no\"}}");
                }
            });
        }
    });
    Server { url, requests }
}

fn config(url: &str) -> LlmConfig {
    LlmConfig {
        base_url: url.to_string(),
        model: "test-model".into(),
        api_key_env: String::new(),
        timeout_seconds: 0.5,
        max_retries: 3,
        backoff_seconds: 0.01,
        ..Default::default()
    }
}

const MASK: &str = r#"{"eef_pos": [0, 0, 1], "eef_rot": [0,0,0,0,0,0,0,0,0], "human": [0, 0, 0], "laptop": [0, 0, 0], "table": [1]}"#;

fn messages() -> Vec<Message> {
    vec![
        Message::system("You predict masks."),
        Message::user("Stay away from the table surface."),
    ]
}

#[test]
fn a_reply_is_cached_and_an_offline_rerun_is_identical() {
    let server = serve(vec![Play::Reply(MASK)]);
    let cache = tempfile::tempdir().unwrap();
    let live = LlmClient::new(config(&server.url), cache.path(), LlmMode::Live).unwrap();
    let reply = live
        .complete(&messages(), 0, 0, "mask of table -1")
        .unwrap();
    assert_eq!(reply, MASK);
    let body = server.requests.lock().unwrap()[0].clone();
    assert_eq!(body["model"], "test-model");
    assert_eq!(
        body["messages"][1]["content"],
        "Stay away from the table surface."
    );
    assert_eq!(body["temperature"], 0.0);
    // Asked again, live: from the cache, no request.
    assert_eq!(live.complete(&messages(), 0, 0, "x").unwrap(), MASK);
    assert_eq!(server.requests.lock().unwrap().len(), 1);
    let offline = LlmClient::new(
        config("http://127.0.0.1:9/v1"),
        cache.path(),
        LlmMode::Offline,
    )
    .unwrap();
    assert_eq!(offline.complete(&messages(), 0, 0, "x").unwrap(), MASK);
    // Another round is another question: a miss offline, naming it and the cache.
    let e = offline
        .complete(&messages(), 1, 0, "mask of table -1, round 1")
        .unwrap_err();
    assert!(matches!(e, LlmError::CacheMiss { .. }), "{e}");
    let e = e.to_string();
    assert!(
        e.contains("round 1") && e.contains(&cache.path().display().to_string()),
        "{e}"
    );
}

#[test]
fn rate_limits_server_errors_truncated_and_slow_replies_are_retried() {
    let server = serve(vec![
        Play::Status(429, Some(0)),
        Play::Status(503, None),
        Play::Truncated,
        Play::Slow(2000, "late"),
        Play::Reply(MASK),
    ]);
    let cache = tempfile::tempdir().unwrap();
    let c = LlmClient::new(
        LlmConfig {
            max_retries: 5,
            ..config(&server.url)
        },
        cache.path(),
        LlmMode::Live,
    )
    .unwrap();
    let start = Instant::now();
    assert_eq!(c.complete(&messages(), 0, 0, "x").unwrap(), MASK);
    assert_eq!(server.requests.lock().unwrap().len(), 5);
    // The slow reply was cut at the 0.5 s timeout, not waited for.
    assert!(
        start.elapsed() < Duration::from_millis(1900),
        "{:?}",
        start.elapsed()
    );
}

#[test]
fn retries_are_bounded_and_errors_say_what_happened() {
    let cache = tempfile::tempdir().unwrap();
    let server = serve(vec![Play::Status(500, None)]);
    let c = LlmClient::new(config(&server.url), cache.path(), LlmMode::Live).unwrap();
    let e = c.complete(&messages(), 0, 0, "x").unwrap_err().to_string();
    assert!(e.contains("HTTP 500") && e.contains("4 attempt"), "{e}");
    assert_eq!(server.requests.lock().unwrap().len(), 4);

    let server = serve(vec![Play::Status(400, None)]);
    let c = LlmClient::new(config(&server.url), cache.path(), LlmMode::Live).unwrap();
    let e = c.complete(&messages(), 0, 0, "x").unwrap_err().to_string();
    assert!(e.contains("HTTP 400") && e.contains("1 attempt"), "{e}");

    let server = serve(vec![Play::NotJson]);
    let c = LlmClient::new(config(&server.url), cache.path(), LlmMode::Live).unwrap();
    let e = c.complete(&messages(), 0, 0, "x").unwrap_err().to_string();
    assert!(e.contains("not a chat completion"), "{e}");

    // Nothing listens: a transport error after the retries.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let c = LlmClient::new(
        config(&format!("http://127.0.0.1:{port}/v1")),
        cache.path(),
        LlmMode::Live,
    )
    .unwrap();
    let e = c.complete(&messages(), 0, 0, "x").unwrap_err();
    assert!(matches!(e, LlmError::Transport { attempts: 4, .. }), "{e}");
    // No failure was cached.
    assert_eq!(std::fs::read_dir(cache.path()).unwrap().count(), 0);
}

#[test]
fn invalid_replies_are_new_attempts_then_a_recorded_failure() {
    let server = serve(vec![
        Play::Reply("I think the table matters."),
        Play::Reply(r#"{"eef_pos": [0, 0, 1], "table": [1]}"#),
        Play::Reply(MASK),
    ]);
    let cache = tempfile::tempdir().unwrap();
    let c = LlmClient::new(config(&server.url), cache.path(), LlmMode::Live).unwrap();
    let parse = |t: &str| parse_mask_reply(t).map_err(|e| e.to_string());
    let a = c.ask(&messages(), 0, "mask", parse).unwrap();
    let mask = a.value.unwrap();
    assert_eq!(mask[2], 1);
    assert_eq!(mask[18], 1);
    assert_eq!(mask.iter().map(|v| *v as usize).sum::<usize>(), 2);
    assert_eq!(a.replies.len(), 3);
    // Offline, the same three attempts replay from the cache.
    let offline = LlmClient::new(config(&server.url), cache.path(), LlmMode::Offline).unwrap();
    let b = offline.ask(&messages(), 0, "mask", parse).unwrap();
    assert_eq!(b.replies, a.replies);
    assert_eq!(server.requests.lock().unwrap().len(), 3);

    let server = serve(vec![Play::Reply("[0, 1]")]);
    let c = LlmClient::new(config(&server.url), cache.path(), LlmMode::Live).unwrap();
    let other = vec![Message::user("Keep the cup upright.")];
    let a = c.ask(&other, 0, "mask", parse).unwrap();
    let why = a.value.unwrap_err();
    assert!(why.contains("2 values"), "{why}");
    assert_eq!(a.replies.len(), 3, "1 + invalid_reply_retries attempts");
}

/// An `https` endpoint is reached through rustls (its ClientHello, a TLS handshake record, is
/// what arrives) with the crypto provider the client configures, and a server that answers in
/// plain text is a transport error after the retries, not a panic.
#[test]
fn https_speaks_tls_with_the_configured_provider() {
    use std::io::Read;
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let first_bytes = Arc::new(Mutex::new(Vec::new()));
    let seen = first_bytes.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut byte = [0u8; 1];
            if stream.read_exact(&mut byte).is_ok() {
                seen.lock().unwrap().push(byte[0]);
            }
            respond(&mut stream, 200, "", &completion(MASK));
        }
    });
    let cache = tempfile::tempdir().unwrap();
    let c = LlmClient::new(
        config(&format!("https://127.0.0.1:{port}/v1")),
        cache.path(),
        LlmMode::Live,
    )
    .unwrap();
    let e = c.complete(&messages(), 0, 0, "x").unwrap_err();
    assert!(matches!(e, LlmError::Transport { attempts: 4, .. }), "{e}");
    let bytes = first_bytes.lock().unwrap().clone();
    assert_eq!(
        bytes,
        vec![0x16; 4],
        "a TLS handshake record on every attempt"
    );
}
