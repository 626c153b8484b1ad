//! The HTTP side of the server: reading one request head, deciding what it
//! may have (a page asset, the stream, or a refusal), and writing plain
//! responses. Only `GET` of the embedded assets and of `/stream` is served.
//!
//! Checks, in order: the method; the `Host` header (a loopback server
//! answers only to loopback names, which stops a DNS-rebinding page from
//! reaching it through a name of its own); the token, on a server that
//! listens beyond loopback (on the page and the stream); the path; for the stream, the `Origin` header
//! (a browser sends it with every WebSocket, and another site's page must
//! not steer the run) and the upgrade headers.

use std::io::{Read, Write};
use std::net::TcpStream;

/// Largest request head read; a longer one is refused.
const MAX_HEAD_BYTES: usize = 8192;
const MAX_HEADERS: usize = 32;

pub const INDEX_HTML: &str = include_str!("assets/index.html");
pub const VIEW_JS: &str = include_str!("assets/view.js");

/// The parts of a request head the server looks at.
#[derive(Debug, Default)]
pub struct Head {
    pub method: String,
    pub path: String,
    pub query: String,
    headers: Vec<(String, String)>,
}

impl Head {
    /// A header's value; names compare without case.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    /// A query parameter's value (no percent-decoding: the token is hex).
    pub fn query_param(&self, name: &str) -> Option<&str> {
        self.query
            .split('&')
            .filter_map(|kv| kv.split_once('='))
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v)
    }

    fn header_has_token(&self, name: &str, token: &str) -> bool {
        self.header(name)
            .is_some_and(|v| v.split(',').any(|t| t.trim().eq_ignore_ascii_case(token)))
    }
}

/// Reads and parses one request head; `None` for a closed, slow, oversize
/// or unparsable request (the connection is then just dropped).
pub fn read_head(stream: &mut TcpStream) -> Option<Head> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
        if buf.len() > MAX_HEAD_BYTES {
            return None;
        }
        let n = stream.read(&mut chunk).ok().filter(|&n| n > 0)?;
        buf.extend_from_slice(&chunk[..n]);
    }
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut req = httparse::Request::new(&mut headers);
    req.parse(&buf).ok()?;
    let target = req.path?;
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    Some(Head {
        method: req.method?.to_string(),
        path: path.to_string(),
        query: query.to_string(),
        headers: req
            .headers
            .iter()
            .map(|h| {
                (
                    h.name.to_string(),
                    String::from_utf8_lossy(h.value).into_owned(),
                )
            })
            .collect(),
    })
}

/// What the server does with a request.
#[derive(Debug, PartialEq, Eq)]
pub enum Route {
    Asset {
        body: &'static str,
        content_type: &'static str,
    },
    /// Upgrade to the WebSocket stream, answering with this accept key.
    Stream {
        accept_key: String,
    },
    Refuse {
        status: u16,
        reason: &'static str,
    },
}

/// How the server was started, as far as requests are concerned.
#[derive(Debug, Clone)]
pub struct Policy {
    /// Listening beyond loopback: the token is required.
    pub token: Option<String>,
}

fn refuse(status: u16, reason: &'static str) -> Route {
    Route::Refuse { status, reason }
}

/// Equal strings, compared in time that does not depend on where they
/// first differ (the token must not leak through response timing).
fn same_secret(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

fn host_name(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("");
    }
    host.rsplit_once(':').map_or(host, |(h, _)| h)
}

fn is_loopback_name(host: &str) -> bool {
    matches!(host_name(host), "127.0.0.1" | "localhost" | "::1")
}

/// The route of one request head under `policy`.
pub fn route(head: &Head, policy: &Policy) -> Route {
    if head.method != "GET" {
        return refuse(405, "Method Not Allowed");
    }
    let Some(host) = head.header("host") else {
        return refuse(400, "Bad Request");
    };
    // The script is the same public code on every install and holds
    // nothing of the run, so it alone goes without the token; the page and
    // the stream need it.
    let needs_token = head.path != "/view.js";
    match &policy.token {
        None if !is_loopback_name(host) => return refuse(403, "Forbidden"),
        Some(t) if needs_token && !head.query_param("token").is_some_and(|q| same_secret(q, t)) => {
            return refuse(403, "Forbidden");
        }
        _ => {}
    }
    match head.path.as_str() {
        "/" | "/index.html" => Route::Asset {
            body: INDEX_HTML,
            content_type: "text/html; charset=utf-8",
        },
        "/view.js" => Route::Asset {
            body: VIEW_JS,
            content_type: "text/javascript; charset=utf-8",
        },
        "/stream" => stream_route(head, host),
        _ => refuse(404, "Not Found"),
    }
}

fn stream_route(head: &Head, host: &str) -> Route {
    let same_origin = |o: &str| {
        o.strip_prefix("http://")
            .is_some_and(|rest| rest.eq_ignore_ascii_case(host))
    };
    if head.header("origin").is_some_and(|o| !same_origin(o)) {
        return refuse(403, "Forbidden");
    }
    let upgrade = head.header_has_token("upgrade", "websocket")
        && head.header_has_token("connection", "upgrade")
        && head.header("sec-websocket-version") == Some("13");
    match head.header("sec-websocket-key") {
        Some(key) if upgrade => Route::Stream {
            accept_key: tungstenite::handshake::derive_accept_key(key.trim().as_bytes()),
        },
        _ => refuse(400, "Bad Request"),
    }
}

/// Writes an asset or a refusal and ends the response. The page keeps its
/// stylesheet inline (one HTML file) and never inserts text it received,
/// so inline styles are allowed; scripts come from the server alone.
pub fn respond(stream: &mut TcpStream, route: &Route) -> std::io::Result<()> {
    let (status, reason, content_type, body) = match route {
        Route::Asset { body, content_type } => (200, "OK", *content_type, *body),
        Route::Refuse { status, reason } => {
            (*status, *reason, "text/plain; charset=utf-8", *reason)
        }
        Route::Stream { .. } => return Ok(()),
    };
    write!(
        stream,
        "HTTP/1.1 {status} {reason}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n\
         Content-Security-Policy: default-src 'self'; style-src 'self' 'unsafe-inline'; connect-src 'self' ws: wss:; img-src 'self' data: blob:\r\n\
         Referrer-Policy: no-referrer\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    stream.flush()
}

/// Writes the WebSocket handshake's answer.
pub fn switch_protocols(stream: &mut TcpStream, accept_key: &str) -> std::io::Result<()> {
    write!(
        stream,
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Accept: {accept_key}\r\n\r\n"
    )?;
    stream.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn head(path: &str, query: &str, headers: &[(&str, &str)]) -> Head {
        Head {
            method: "GET".into(),
            path: path.into(),
            query: query.into(),
            headers: headers
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
        }
    }
    const LOCAL: Policy = Policy { token: None };

    #[test]
    fn a_loopback_server_answers_loopback_names_only() {
        for host in ["127.0.0.1:8080", "localhost:1", "[::1]:80"] {
            assert!(matches!(
                route(&head("/", "", &[("Host", host)]), &LOCAL),
                Route::Asset { .. }
            ));
        }
        let rebound = route(&head("/", "", &[("Host", "evil.example:8080")]), &LOCAL);
        assert_eq!(rebound, refuse(403, "Forbidden"));
        assert_eq!(
            route(&head("/", "", &[]), &LOCAL),
            refuse(400, "Bad Request")
        );
    }

    #[test]
    fn the_stream_refuses_another_origin_and_a_plain_get() {
        let ws = [
            ("Host", "127.0.0.1:9"),
            ("Upgrade", "websocket"),
            ("Connection", "keep-alive, Upgrade"),
            ("Sec-WebSocket-Version", "13"),
            ("Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="),
        ];
        let Route::Stream { accept_key } = route(&head("/stream", "", &ws), &LOCAL) else {
            panic!("not upgraded");
        };
        // RFC 6455's own example.
        assert_eq!(accept_key, "s3pPLMBiTxaQ9kYGzzhZRbK+xOo=");
        let mut cross = ws.to_vec();
        cross.push(("Origin", "http://evil.example"));
        assert_eq!(
            route(&head("/stream", "", &cross), &LOCAL),
            refuse(403, "Forbidden")
        );
        let mut same = ws.to_vec();
        same.push(("Origin", "http://127.0.0.1:9"));
        assert!(matches!(
            route(&head("/stream", "", &same), &LOCAL),
            Route::Stream { .. }
        ));
        assert_eq!(
            route(&head("/stream", "", &ws[..1]), &LOCAL),
            refuse(400, "Bad Request")
        );
    }

    #[test]
    fn the_token_is_compared_whole() {
        let p = Policy {
            token: Some("abcd".into()),
        };
        let h = [("Host", "10.0.0.2:80")];
        assert!(matches!(
            route(&head("/", "token=abcd", &h), &p),
            Route::Asset { .. }
        ));
        for q in ["", "token=abc", "token=abcde", "token=ABCD", "x=abcd"] {
            assert_eq!(
                route(&head("/", q, &h), &p),
                refuse(403, "Forbidden"),
                "{q}"
            );
        }
    }
}
