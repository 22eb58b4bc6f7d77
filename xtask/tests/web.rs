//! `cargo xtask web-serve` / `web-test` without a browser: the static server (a file served
//! with its content type, `..` refused, 404) and the browser depth's decoding and comparison.

#![allow(dead_code)]

#[path = "../src/static_server.rs"]
mod static_server;
#[path = "../src/web_depth.rs"]
mod web_depth;

use static_server::{resolve, StaticServer};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use web_depth::{agreement, base64_decode, f32_le};

/// A raw HTTP/1.1 request to `server`; the status line and the body.
fn get(server: &StaticServer, target: &str) -> (String, String, Vec<u8>) {
    let mut s = TcpStream::connect(server.addr()).unwrap();
    write!(s, "GET {target} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut all = Vec::new();
    s.read_to_end(&mut all).unwrap();
    let split = all.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8(all[..split].to_vec()).unwrap();
    let status = head.lines().next().unwrap().to_string();
    let ctype = head
        .lines()
        .find_map(|l| l.strip_prefix("Content-Type: "))
        .unwrap_or("")
        .to_string();
    (status, ctype, all[split + 4..].to_vec())
}

#[test]
fn the_server_serves_files_with_their_types_and_refuses_dot_dot() {
    let dir = tempfile::tempdir().unwrap();
    let site = dir.path().join("site");
    std::fs::create_dir_all(site.join("pkg")).unwrap();
    std::fs::write(site.join("index.html"), "<p>hi</p>").unwrap();
    std::fs::write(site.join("pkg/a b.wasm"), b"\0asm").unwrap();
    std::fs::write(site.join("pkg/x.js"), "export{}").unwrap();
    std::fs::write(dir.path().join("secret.txt"), "no").unwrap();
    let server = StaticServer::start(&site, 0).unwrap();
    assert!(server.url().starts_with("http://127.0.0.1:"));

    let (status, ctype, body) = get(&server, "/index.html?autorun=1");
    assert_eq!(
        (status.as_str(), body.as_slice()),
        ("HTTP/1.1 200 OK", &b"<p>hi</p>"[..])
    );
    assert!(ctype.starts_with("text/html"), "{ctype}");
    assert_eq!(get(&server, "/").2, b"<p>hi</p>");
    let (status, ctype, body) = get(&server, "/pkg/a%20b.wasm");
    assert_eq!(
        (status.as_str(), ctype.as_str()),
        ("HTTP/1.1 200 OK", "application/wasm")
    );
    assert_eq!(body, b"\0asm");
    assert_eq!(get(&server, "/pkg/x.js").1, "text/javascript");
    for bad in [
        "/../secret.txt",
        "/pkg/../../secret.txt",
        "/%2e%2e/secret.txt",
        "/a\\..\\b",
    ] {
        assert_eq!(get(&server, bad).0, "HTTP/1.1 400 Bad Request", "{bad}");
    }
    assert_eq!(get(&server, "/nope.png").0, "HTTP/1.1 404 Not Found");
    drop(server);
}

#[test]
fn resolve_keeps_inside_the_root() {
    let root = Path::new("/srv");
    assert_eq!(resolve(root, "/").unwrap(), Path::new("/srv/index.html"));
    assert_eq!(
        resolve(root, "/a/b.png#x").unwrap(),
        Path::new("/srv/a/b.png")
    );
    for bad in [
        "",
        "x",
        "/a/../b",
        "/./a",
        "//etc/passwd",
        "/%zz",
        "/a%00b",
        "/..%2fx",
    ] {
        assert_eq!(resolve(root, bad), None, "{bad:?}");
    }
}

#[test]
fn base64_decodes_with_and_without_padding() {
    assert_eq!(base64_decode("").unwrap(), b"");
    assert_eq!(base64_decode("TWFu").unwrap(), b"Man");
    assert_eq!(base64_decode("TWE=").unwrap(), b"Ma");
    assert_eq!(base64_decode("TQ==").unwrap(), b"M");
    assert_eq!(base64_decode("TQ").unwrap(), b"M");
    assert_eq!(base64_decode("+/8=").unwrap(), [0xfb, 0xff]);
    assert!(base64_decode("TQ=x").is_err());
    assert!(base64_decode("T").is_err());
    assert!(base64_decode("T$").is_err());
    // Two float32, little-endian: what a page's btoa of a Float32Array's bytes gives.
    let floats = [1.5f32, -0.25];
    let bytes: Vec<u8> = floats.iter().flat_map(|f| f.to_le_bytes()).collect();
    assert_eq!(bytes, base64_decode("AADAPwAAgL4=").unwrap());
    assert_eq!(f32_le(&bytes).unwrap(), floats);
    assert!(f32_le(&bytes[..7]).is_err());
}

#[test]
fn the_agreement_counts_differences_and_non_finite_values() {
    let native = [1.0f32, 2.0, 0.0, f32::NAN];
    let a = agreement(&[1.0, 2.0005, 0.0, f32::NAN], &native, 1e-3).unwrap();
    assert_eq!((a.pixels, a.mismatched, a.browser_non_finite), (4, 0, 1));
    assert!((a.max_abs - 5e-4).abs() < 1e-7 && (a.mean_abs - 5e-4 / 3.0).abs() < 1e-7);
    assert!(a.ok(), "{}", a.line());
    assert!(a
        .line()
        .starts_with("web-test: browser vs native CLI over 4 pixels: max |diff| "));
    assert!(a.line().ends_with(": ok"), "{}", a.line());

    let b = agreement(&[1.0, 2.01, 0.0, 1.0], &native, 1e-3).unwrap();
    assert_eq!(b.mismatched, 1);
    assert!(!b.ok() && b.line().ends_with(": MISMATCH"), "{}", b.line());
    let c = agreement(&[1.0, 2.0, f32::INFINITY, f32::NAN], &native, 1e-3).unwrap();
    assert!(!c.ok() && c.mismatched == 1 && c.max_abs == 0.0);
    assert!(agreement(&[1.0], &native, 1e-3).is_err());
}
