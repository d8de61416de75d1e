//! Test support shared by the LLM tests: reading one HTTP request off a connection (a
//! chat-completions server on 127.0.0.1 plays the other side).

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;

/// Reads the request headers and the `Content-Length` body from `stream`; `None` when the
/// connection ends first.
pub fn read_request_body(stream: &TcpStream) -> Option<Vec<u8>> {
    let mut reader = BufReader::new(stream.try_clone().ok()?);
    let mut length = 0;
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line).ok()? == 0 {
            return None;
        }
        if let Some(v) = line.to_lowercase().strip_prefix("content-length:") {
            length = v.trim().parse().ok()?;
        }
        if line == "\r\n" {
            break;
        }
    }
    let mut body = vec![0; length];
    reader.read_exact(&mut body).ok()?;
    Some(body)
}
