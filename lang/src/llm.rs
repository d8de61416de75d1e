//! The LLM client: chat completions from any OpenAI-compatible endpoint (OpenAI, vLLM,
//! llama.cpp server, Ollama), with timeouts, bounded retries with backoff, and an on-disk cache
//! keyed by a hash of (model, messages, parameters, round, attempt), so that reruns are offline
//! and identical. Invalid replies are retried as new attempts, then recorded as failures.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Errors of the LLM client (a reply that is merely invalid is not one: see [`Answer`]).
#[derive(Debug, thiserror::Error)]
pub enum LlmError {
    /// Offline mode and the request is not in the cache.
    #[error(
        "offline: request {key} ({what}) is not in the cache {cache}; run once with a live endpoint"
    )]
    CacheMiss {
        /// Cache key of the request.
        key: String,
        /// What was asked.
        what: String,
        /// The cache directory.
        cache: PathBuf,
    },
    /// The endpoint answered with an HTTP error status (after retries, for 429 and 5xx).
    #[error("{url}: HTTP {status} after {attempts} attempt(s): {body}")]
    Status {
        /// The endpoint.
        url: String,
        /// Last status.
        status: u16,
        /// Requests made.
        attempts: u32,
        /// Start of the last body.
        body: String,
    },
    /// The endpoint could not be reached or did not answer in time (after retries).
    #[error("{url}: {message} after {attempts} attempt(s)")]
    Transport {
        /// The endpoint.
        url: String,
        /// What went wrong last.
        message: String,
        /// Requests made.
        attempts: u32,
    },
    /// No API key where one was configured to be read from.
    #[error("no API key: set the environment variable {0} (or api_key_env = \"\" for none)")]
    MissingKey(String),
    /// A configuration value is out of range.
    #[error("invalid LLM setting `{key}`: {message}")]
    Config {
        /// The key.
        key: String,
        /// Why.
        message: String,
    },
    /// A cache file could not be read or written.
    #[error("{path}: {message}")]
    Cache {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Result alias of this module.
pub type LlmResult<T> = std::result::Result<T, LlmError>;

/// Where and how to ask.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LlmConfig {
    /// Base URL of the OpenAI-compatible API, e.g. `https://api.openai.com/v1` or
    /// `http://127.0.0.1:8080/v1`; requests go to `{base_url}/chat/completions`.
    pub base_url: String,
    /// Model name sent with every request.
    pub model: String,
    /// Environment variable holding the API key (empty: send no key, e.g. a local server).
    pub api_key_env: String,
    /// Sampling temperature.
    pub temperature: f32,
    /// Upper bound on reply tokens (not sent when absent).
    pub max_tokens: Option<u32>,
    /// Timeout of one request, seconds.
    pub timeout_seconds: f64,
    /// Retries after a transport error, a timeout, HTTP 429 or 5xx.
    pub max_retries: u32,
    /// First backoff, seconds; doubled at every retry (a Retry-After header overrides it).
    pub backoff_seconds: f64,
    /// New attempts after a reply that does not validate, before it is recorded as a failure.
    pub invalid_reply_retries: u32,
}

impl Default for LlmConfig {
    fn default() -> Self {
        LlmConfig {
            base_url: "https://api.openai.com/v1".into(),
            model: "gpt-4o".into(),
            api_key_env: "OPENAI_API_KEY".into(),
            temperature: 0.0,
            max_tokens: None,
            timeout_seconds: 120.0,
            max_retries: 4,
            backoff_seconds: 2.0,
            invalid_reply_retries: 2,
        }
    }
}

impl LlmConfig {
    /// Checks the values.
    pub fn validate(&self) -> LlmResult<()> {
        let bad = |key: &str, message: String| {
            Err(LlmError::Config {
                key: key.into(),
                message,
            })
        };
        if !(self.base_url.starts_with("http://") || self.base_url.starts_with("https://")) {
            return bad(
                "base_url",
                format!("{:?} is not an http(s) URL", self.base_url),
            );
        }
        if self.model.trim().is_empty() {
            return bad("model", "must not be empty".into());
        }
        if !(self.temperature.is_finite() && (0.0..=2.0).contains(&self.temperature)) {
            return bad(
                "temperature",
                format!("{} is not in [0, 2]", self.temperature),
            );
        }
        if !(self.timeout_seconds.is_finite() && self.timeout_seconds > 0.0) {
            return bad(
                "timeout_seconds",
                format!("{} is not > 0", self.timeout_seconds),
            );
        }
        if !(self.backoff_seconds.is_finite() && self.backoff_seconds >= 0.0) {
            return bad(
                "backoff_seconds",
                format!("{} is not >= 0", self.backoff_seconds),
            );
        }
        Ok(())
    }
}

/// Whether the endpoint may be asked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LlmMode {
    /// The cache first, then the endpoint.
    Live,
    /// The cache only; a miss is an error.
    Offline,
}

/// One chat message.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Message {
    /// `system` or `user`.
    pub role: String,
    /// Its text.
    pub content: String,
}

impl Message {
    /// A system message.
    pub fn system(content: impl Into<String>) -> Self {
        Message {
            role: "system".into(),
            content: content.into(),
        }
    }

    /// A user message.
    pub fn user(content: impl Into<String>) -> Self {
        Message {
            role: "user".into(),
            content: content.into(),
        }
    }
}

/// Everything that determines a reply; its hash is the cache key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CachedRequest {
    /// Model.
    pub model: String,
    /// Messages.
    pub messages: Vec<Message>,
    /// Temperature.
    pub temperature: f32,
    /// Token bound.
    pub max_tokens: Option<u32>,
    /// Query round (independent samples of the same question).
    pub round: u32,
    /// Attempt within the round (after invalid replies).
    pub attempt: u32,
}

impl CachedRequest {
    /// The cache key: SHA-256 (hex) of the request's JSON.
    pub fn key(&self) -> String {
        let json = serde_json::to_vec(self).expect("requests serialise");
        Sha256::digest(&json)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

/// A cache file: the request and the reply text.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CacheEntry {
    /// The request.
    pub request: CachedRequest,
    /// The reply's message content.
    pub reply: String,
}

/// The outcome of one question: the validated value, or why every attempt failed, with the
/// replies seen.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer<T> {
    /// The value, or the reason of the last invalid reply.
    pub value: Result<T, String>,
    /// Every reply received, in attempt order.
    pub replies: Vec<String>,
}

/// A chat-completions client with its cache.
pub struct LlmClient {
    config: LlmConfig,
    cache: PathBuf,
    mode: LlmMode,
    key: Option<String>,
    agent: ureq::Agent,
}

impl LlmClient {
    /// A client caching into `cache`. In live mode the API key is read from the configured
    /// environment variable (none when `api_key_env` is empty).
    pub fn new(config: LlmConfig, cache: &Path, mode: LlmMode) -> LlmResult<Self> {
        config.validate()?;
        let key = if mode == LlmMode::Live && !config.api_key_env.is_empty() {
            Some(
                std::env::var(&config.api_key_env)
                    .ok()
                    .filter(|k| !k.is_empty())
                    .ok_or_else(|| LlmError::MissingKey(config.api_key_env.clone()))?,
            )
        } else {
            None
        };
        // rustls with the ring provider (ring builds in seconds; aws-lc-sys, ureq's default,
        // is a C library of minutes). rustls 0.23.48 deprecated ring's provider for lacking
        // post-quantum key exchange, which a chat-completions client does not need: its
        // X25519 and ECDSA/RSA suites are the ones every TLS 1.3 endpoint offers.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        let tls = ureq::tls::TlsConfig::builder()
            .provider(ureq::tls::TlsProvider::Rustls)
            .unversioned_rustls_crypto_provider(std::sync::Arc::new(provider))
            .build();
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs_f64(config.timeout_seconds)))
            .http_status_as_error(false)
            .tls_config(tls)
            .build()
            .into();
        Ok(LlmClient {
            config,
            cache: cache.to_path_buf(),
            mode,
            key,
            agent,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LlmConfig {
        &self.config
    }

    fn entry_path(&self, key: &str) -> PathBuf {
        self.cache.join(format!("{key}.json"))
    }

    fn read_cache(&self, request: &CachedRequest) -> LlmResult<Option<String>> {
        let path = self.entry_path(&request.key());
        if !path.exists() {
            return Ok(None);
        }
        let bad = |message: String| LlmError::Cache {
            path: path.clone(),
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
        let entry: CacheEntry = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if entry.request != *request {
            return Err(bad("holds another request than its name says".into()));
        }
        Ok(Some(entry.reply))
    }

    /// The reply to `messages` (round `round`, attempt `attempt`): from the cache, or asked and
    /// cached. `what` names the question in errors.
    pub fn complete(
        &self,
        messages: &[Message],
        round: u32,
        attempt: u32,
        what: &str,
    ) -> LlmResult<String> {
        let request = CachedRequest {
            model: self.config.model.clone(),
            messages: messages.to_vec(),
            temperature: self.config.temperature,
            max_tokens: self.config.max_tokens,
            round,
            attempt,
        };
        if let Some(reply) = self.read_cache(&request)? {
            return Ok(reply);
        }
        if self.mode == LlmMode::Offline {
            return Err(LlmError::CacheMiss {
                key: request.key(),
                what: what.to_string(),
                cache: self.cache.clone(),
            });
        }
        let reply = self.post(&request)?;
        let entry = CacheEntry {
            request: request.clone(),
            reply: reply.clone(),
        };
        let path = self.entry_path(&request.key());
        let text = serde_json::to_string_pretty(&entry).expect("entries serialise") + "\n";
        crate::write_atomically(&path, text.as_bytes()).map_err(|e| LlmError::Cache {
            path: path.clone(),
            message: e.to_string(),
        })?;
        Ok(reply)
    }

    /// Asks until `parse` accepts a reply (at most 1 + `invalid_reply_retries` attempts); a
    /// question whose every reply is invalid is an [`Answer`] with the reason, not an error.
    pub fn ask<T>(
        &self,
        messages: &[Message],
        round: u32,
        what: &str,
        parse: impl Fn(&str) -> Result<T, String>,
    ) -> LlmResult<Answer<T>> {
        let mut replies = Vec::new();
        let mut last = String::new();
        for attempt in 0..=self.config.invalid_reply_retries {
            let reply = self.complete(messages, round, attempt, what)?;
            let parsed = parse(&reply);
            replies.push(reply);
            match parsed {
                Ok(v) => {
                    return Ok(Answer {
                        value: Ok(v),
                        replies,
                    });
                }
                Err(e) => last = e,
            }
        }
        Ok(Answer {
            value: Err(last),
            replies,
        })
    }

    fn url(&self) -> String {
        format!(
            "{}/chat/completions",
            self.config.base_url.trim_end_matches('/')
        )
    }

    fn body(&self, request: &CachedRequest) -> Vec<u8> {
        let mut body = serde_json::json!({
            "model": request.model,
            "messages": request.messages,
            "temperature": request.temperature,
            "n": 1,
            // Servers that honour it (vLLM, llama.cpp, Ollama) then sample reproducibly.
            "seed": u64::from(request.round) * 1000 + u64::from(request.attempt),
        });
        if let Some(m) = request.max_tokens {
            body["max_tokens"] = m.into();
        }
        serde_json::to_vec(&body).expect("bodies serialise")
    }

    /// Sends one request, retrying transport errors, timeouts, 429 and 5xx with backoff.
    fn post(&self, request: &CachedRequest) -> LlmResult<String> {
        let url = self.url();
        let body = self.body(request);
        let mut wait = self.config.backoff_seconds;
        let mut attempts = 0;
        loop {
            attempts += 1;
            let last_try = attempts > self.config.max_retries;
            let mut call = self
                .agent
                .post(&url)
                .header("Content-Type", "application/json");
            if let Some(k) = &self.key {
                call = call.header("Authorization", format!("Bearer {k}"));
            }
            let (retry, retry_after, failure) = match call.send(&body[..]) {
                Ok(mut response) => {
                    let status = response.status().as_u16();
                    let retry_after = response
                        .headers()
                        .get("retry-after")
                        .and_then(|v| v.to_str().ok())
                        .and_then(|v| v.trim().parse::<f64>().ok())
                        .filter(|v| v.is_finite() && *v >= 0.0);
                    match response.body_mut().read_to_string() {
                        Ok(text) if status == 200 => match reply_content(&text) {
                            Ok(content) => return Ok(content),
                            // A 200 whose body is not a completion: a broken or truncated reply.
                            Err(message) => (true, None, Err(message)),
                        },
                        Ok(text) => {
                            let retry = status == 429 || status >= 500;
                            let body: String = text.chars().take(300).collect();
                            (retry, retry_after, Ok((status, body)))
                        }
                        Err(e) => (true, None, Err(format!("reading the reply: {e}"))),
                    }
                }
                Err(e) => (true, None, Err(e.to_string())),
            };
            if !retry || last_try {
                return Err(match failure {
                    Ok((status, body)) => LlmError::Status {
                        url,
                        status,
                        attempts,
                        body,
                    },
                    Err(message) => LlmError::Transport {
                        url,
                        message,
                        attempts,
                    },
                });
            }
            std::thread::sleep(Duration::from_secs_f64(
                retry_after.unwrap_or(wait).min(60.0),
            ));
            wait *= 2.0;
        }
    }
}

/// The message content of a chat-completions response body.
fn reply_content(body: &str) -> Result<String, String> {
    let v: serde_json::Value = serde_json::from_str(body)
        .map_err(|e| format!("the reply is not a chat completion (JSON: {e})"))?;
    v.pointer("/choices/0/message/content")
        .and_then(|c| c.as_str())
        .map(str::to_string)
        .ok_or_else(|| "the reply has no choices[0].message.content".to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_depend_on_everything_that_shapes_a_reply() {
        let r = CachedRequest {
            model: "m".into(),
            messages: vec![Message::user("hi")],
            temperature: 0.0,
            max_tokens: None,
            round: 0,
            attempt: 0,
        };
        let k = r.key();
        assert_eq!(k.len(), 64);
        for changed in [
            CachedRequest {
                model: "n".into(),
                ..r.clone()
            },
            CachedRequest {
                round: 1,
                ..r.clone()
            },
            CachedRequest {
                attempt: 1,
                ..r.clone()
            },
            CachedRequest {
                temperature: 0.7,
                ..r.clone()
            },
            CachedRequest {
                messages: vec![Message::user("hi!")],
                ..r.clone()
            },
        ] {
            assert_ne!(changed.key(), k);
        }
        assert_eq!(r.clone().key(), k);
    }

    #[test]
    fn bad_settings_are_named() {
        let c = LlmConfig {
            base_url: "localhost:8080".into(),
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("base_url"));
        let c = LlmConfig {
            temperature: f32::NAN,
            ..Default::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("temperature")
        );
        assert!(reply_content("{\"choices\": []}").is_err());
        assert_eq!(
            reply_content("{\"choices\": [{\"message\": {\"content\": \"x\"}}]}").unwrap(),
            "x"
        );
    }
}
