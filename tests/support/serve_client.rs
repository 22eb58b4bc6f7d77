//! A small blocking HTTP/1.1 client for `dcirnet serve` (std only): requests with
//! `Connection: close`, multipart/form-data bodies, and replies parsed whole (Content-Length or
//! chunked bodies, multipart/mixed parts). Shared by `tests/serve.rs` and `cargo xtask load`.

#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

/// An HTTP reply.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    /// The `error` of a JSON error body.
    pub fn error(&self) -> String {
        let v: serde_json::Value = serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()));
        v["error"].as_str().expect("an error field").to_string()
    }
}

/// Sends `request` (with `Host` and `Connection: close` added after the request line) and
/// reads the reply to the end.
pub fn http(addr: SocketAddr, request: &[u8]) -> Reply {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(600))).unwrap();
    let line_end = request.windows(2).position(|w| w == b"\r\n").unwrap() + 2;
    s.write_all(&request[..line_end]).unwrap();
    s.write_all(format!("Host: {addr}\r\nConnection: close\r\n").as_bytes())
        .unwrap();
    // The server may answer (413, 503) and close before the whole body is sent.
    let _ = s.write_all(&request[line_end..]);
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    parse_reply(&raw)
}

/// `POST /v1/complete` with `form`, and `extra_headers` (each line ending in `\r\n`).
pub fn post_form(addr: SocketAddr, form: &Form, extra_headers: &str) -> Reply {
    let (ctype, body) = form.encode();
    let mut req = format!(
        "POST /v1/complete HTTP/1.1\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\n{extra_headers}\r\n",
        body.len()
    )
    .into_bytes();
    req.extend(body);
    http(addr, &req)
}

/// Parses a whole reply.
pub fn parse_reply(raw: &[u8]) -> Reply {
    let end = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no reply header in {:?}", String::from_utf8_lossy(raw)));
    let head = String::from_utf8_lossy(&raw[..end]).into_owned();
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let mut body = raw[end + 4..].to_vec();
    let chunked = headers
        .iter()
        .any(|(k, v)| k.eq_ignore_ascii_case("transfer-encoding") && v.contains("chunked"));
    if chunked {
        let mut out = Vec::new();
        let mut rest = &body[..];
        loop {
            let nl = rest.windows(2).position(|w| w == b"\r\n").unwrap();
            let n = usize::from_str_radix(std::str::from_utf8(&rest[..nl]).unwrap().trim(), 16)
                .unwrap();
            if n == 0 {
                break;
            }
            out.extend_from_slice(&rest[nl + 2..nl + 2 + n]);
            rest = &rest[nl + 4 + n..];
        }
        body = out;
    }
    Reply {
        status,
        headers,
        body,
    }
}

/// A multipart/form-data body.
#[derive(Clone, Default)]
pub struct Form {
    parts: Vec<(String, Option<String>, Vec<u8>)>,
}

impl Form {
    pub fn file(mut self, field: &str, filename: &str, bytes: Vec<u8>) -> Self {
        self.parts
            .push((field.into(), Some(filename.into()), bytes));
        self
    }

    pub fn text(mut self, field: &str, value: &str) -> Self {
        self.parts
            .push((field.into(), None, value.as_bytes().to_vec()));
        self
    }

    pub fn encode(&self) -> (String, Vec<u8>) {
        let boundary = "test-boundary-7d1f0c";
        let mut body = Vec::new();
        for (field, filename, bytes) in &self.parts {
            let fname = filename
                .as_ref()
                .map(|f| format!("; filename=\"{f}\""))
                .unwrap_or_default();
            body.extend(
                format!("--{boundary}\r\nContent-Disposition: form-data; name=\"{field}\"{fname}\r\n\r\n")
                    .into_bytes(),
            );
            body.extend(bytes);
            body.extend(b"\r\n");
        }
        body.extend(format!("--{boundary}--\r\n").into_bytes());
        (format!("multipart/form-data; boundary={boundary}"), body)
    }
}

/// The parts of a multipart/mixed reply: (name, content type, bytes).
pub fn mixed_parts(r: &Reply) -> Vec<(String, String, Vec<u8>)> {
    let ctype = r.header("content-type").unwrap();
    assert!(ctype.starts_with("multipart/mixed"), "{ctype}");
    let boundary = ctype.split("boundary=").nth(1).unwrap();
    let delim = format!("--{boundary}");
    let mut out = Vec::new();
    let b = &r.body[..];
    let find = |from: usize, pat: &[u8]| {
        b[from..]
            .windows(pat.len())
            .position(|w| w == pat)
            .map(|p| p + from)
    };
    let mut pos = find(0, delim.as_bytes()).unwrap();
    loop {
        let after = pos + delim.len();
        if b[after..].starts_with(b"--") {
            break;
        }
        let head_end = find(after, b"\r\n\r\n").unwrap();
        let head = String::from_utf8_lossy(&b[after + 2..head_end]).into_owned();
        let get = |k: &str| {
            head.split("\r\n")
                .find_map(|l| l.strip_prefix(k))
                .map(|v| v.trim().to_string())
                .unwrap()
        };
        let len: usize = get("Content-Length:").parse().unwrap();
        let name = get("Content-Disposition:")
            .split("name=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .to_string();
        let start = head_end + 4;
        out.push((name, get("Content-Type:"), b[start..start + len].to_vec()));
        pos = start + len + 2;
        assert!(b[pos..].starts_with(delim.as_bytes()));
    }
    out
}
