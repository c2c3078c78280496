//! The HTTP/1.1 layer of `unigesture serve`: one request per connection, read with limits a
//! server facing arbitrary clients needs and that `tiny_http` does not offer — a cap on the
//! request head (431), a deadline for the head and for the body (408), a `Content-Length` body
//! only (411 otherwise), and timeouts on every read and write. Request parsing is `httparse`'s,
//! query strings `form_urlencoded`'s ([`query`]).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// Limits on what a client may send.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// The request line and headers together, in bytes.
    pub head_bytes: usize,
    /// Headers at most.
    pub headers: usize,
    /// Time allowed for the head, and for the body, each counted from its first byte's wait.
    pub timeout: Duration,
}

impl Default for Limits {
    fn default() -> Limits {
        Limits { head_bytes: 16 * 1024, headers: 64, timeout: Duration::from_secs(10) }
    }
}

/// A request's head and the bytes of its body already read with it.
#[derive(Debug)]
pub struct Head {
    /// `GET`, `POST`, …
    pub method: String,
    /// The request target (path and query).
    pub url: String,
    /// (name, value) pairs as sent.
    pub headers: Vec<(String, String)>,
    /// Body bytes that arrived with the head.
    pub(crate) early_body: Vec<u8>,
}

impl Head {
    /// The value of header `name` (case-insensitive).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }

    /// The path, without the query.
    pub fn path(&self) -> &str {
        self.url.split('?').next().unwrap_or("/")
    }
}

/// A request that cannot be served, with the status to answer (or none when the client is gone).
#[derive(Debug)]
pub struct Refusal(pub Option<u16>, pub String);

fn io_refusal(e: &std::io::Error, what: &str) -> Refusal {
    match e.kind() {
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
            Refusal(Some(408), format!("the {what} did not arrive in time"))
        }
        _ => Refusal(None, format!("reading the {what}: {e}")),
    }
}

/// Parses a complete request head from `bytes`: `Ok(None)` while more bytes are needed, else the
/// head and where the body starts.
pub fn parse_head(bytes: &[u8], limits: &Limits) -> Result<Option<(Head, usize)>, Refusal> {
    let mut headers = vec![httparse::EMPTY_HEADER; limits.headers];
    let mut req = httparse::Request::new(&mut headers);
    match req.parse(bytes) {
        Ok(httparse::Status::Partial) => Ok(None),
        Ok(httparse::Status::Complete(end)) => {
            if req.version != Some(1) && req.version != Some(0) {
                return Err(Refusal(Some(505), "only HTTP/1.x is served".into()));
            }
            let headers = req
                .headers
                .iter()
                .map(|h| (h.name.to_string(), String::from_utf8_lossy(h.value).into_owned()))
                .collect();
            let head = Head {
                method: req.method.unwrap_or("GET").to_string(),
                url: req.path.unwrap_or("/").to_string(),
                headers,
                early_body: Vec::new(),
            };
            Ok(Some((head, end)))
        }
        Err(httparse::Error::TooManyHeaders) => {
            Err(Refusal(Some(431), format!("more than {} request headers", limits.headers)))
        }
        Err(e) => Err(Refusal(Some(400), format!("malformed request: {e}"))),
    }
}

/// Reads a request head from `stream` within the limits.
pub fn read_head(stream: &mut TcpStream, limits: &Limits) -> Result<Head, Refusal> {
    let start = Instant::now();
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 4096];
    loop {
        let left = limits.timeout.checked_sub(start.elapsed()).filter(|d| !d.is_zero());
        let Some(left) = left else { return Err(Refusal(Some(408), "the request head did not arrive in time".into())) };
        stream.set_read_timeout(Some(left)).map_err(|e| Refusal(None, e.to_string()))?;
        let n = stream.read(&mut chunk).map_err(|e| io_refusal(&e, "request head"))?;
        if n == 0 {
            return Err(Refusal(None, "the client closed the connection".into()));
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some((mut head, end)) = parse_head(&buf, limits)? {
            head.early_body = buf[end..].to_vec();
            return Ok(head);
        }
        if buf.len() > limits.head_bytes {
            return Err(Refusal(Some(431), format!("the request head exceeds {} bytes", limits.head_bytes)));
        }
    }
}

/// Reads the body `head` announces, refusing one over `max` bytes before reading it.
pub fn read_body(stream: &mut TcpStream, head: &Head, max: usize, limits: &Limits) -> Result<Vec<u8>, Refusal> {
    if head.header("Transfer-Encoding").is_some() {
        return Err(Refusal(Some(411), "send the body with a Content-Length".into()));
    }
    let len = match head.header("Content-Length") {
        None => 0,
        Some(v) => v.trim().parse::<usize>().map_err(|_| Refusal(Some(400), format!("bad Content-Length '{v}'")))?,
    };
    if len > max {
        return Err(Refusal(Some(413), format!("the upload is {len} bytes; the limit is {max} (see --max-upload-mb)")));
    }
    let mut body = head.early_body.clone();
    body.truncate(len);
    let start = Instant::now();
    let mut chunk = vec![0u8; 64 * 1024];
    while body.len() < len {
        let left = limits.timeout.checked_sub(start.elapsed()).filter(|d| !d.is_zero());
        let Some(left) = left else { return Err(Refusal(Some(408), "the request body did not arrive in time".into())) };
        stream.set_read_timeout(Some(left)).map_err(|e| Refusal(None, e.to_string()))?;
        let want = (len - body.len()).min(chunk.len());
        let n = stream.read(&mut chunk[..want]).map_err(|e| io_refusal(&e, "request body"))?;
        if n == 0 {
            return Err(Refusal(None, "the client closed the connection before the body ended".into()));
        }
        body.extend_from_slice(&chunk[..n]);
    }
    Ok(body)
}

/// The reason phrase of the statuses the server answers.
fn reason(status: u16) -> &'static str {
    match status {
        101 => "Switching Protocols",
        200 => "OK",
        204 => "No Content",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        411 => "Length Required",
        413 => "Content Too Large",
        426 => "Upgrade Required",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        505 => "HTTP Version Not Supported",
        _ => "",
    }
}

/// Writes a response and closes the connection: the writing side first, then whatever the client
/// still sends (a refused upload's body) is read and dropped for up to a second, so that closing
/// with unread bytes does not reset the connection before the client has read the answer.
/// Errors (a client that went away) are ignored.
pub fn respond(stream: &mut TcpStream, status: u16, content_type: &str, body: &[u8], extra: &[(&str, String)]) {
    let mut head = format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nCache-Control: no-store\r\n\
         X-Content-Type-Options: nosniff\r\nConnection: close\r\n",
        reason(status),
        body.len()
    );
    for (k, v) in extra {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    let _ = stream.set_write_timeout(Some(Duration::from_secs(30)));
    let _ = stream.write_all(head.as_bytes()).and_then(|()| stream.write_all(body)).and_then(|()| stream.flush());
    let _ = stream.shutdown(std::net::Shutdown::Write);
    let deadline = Instant::now() + Duration::from_secs(1);
    let mut sink = [0u8; 16 * 1024];
    let mut drained = 0usize;
    while drained < 64 << 20 {
        let Some(left) = deadline.checked_duration_since(Instant::now()).filter(|d| !d.is_zero()) else { break };
        if stream.set_read_timeout(Some(left)).is_err() {
            break;
        }
        match stream.read(&mut sink) {
            Ok(0) | Err(_) => break,
            Ok(n) => drained += n,
        }
    }
}

/// Writes the `101 Switching Protocols` answer of a WebSocket handshake.
pub fn accept_websocket(stream: &mut TcpStream, key: &str) -> std::io::Result<()> {
    let accept = tungstenite::handshake::derive_accept_key(key.as_bytes());
    let head = format!(
        "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: {accept}\r\n\r\n"
    );
    stream.write_all(head.as_bytes())?;
    stream.flush()
}

/// `key=value` pairs of a query string, percent-decoded (`+` is a space; a `%` not followed by
/// two hex digits stays as it is; bytes that are not UTF-8 become U+FFFD).
pub fn query(url: &str) -> Vec<(String, String)> {
    let Some((_, q)) = url.split_once('?') else { return Vec::new() };
    form_urlencoded::parse(q.as_bytes()).map(|(k, v)| (k.into_owned(), v.into_owned())).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heads_parse_with_their_limits() {
        let l = Limits::default();
        assert!(parse_head(b"GET / HTTP/1.1\r\nHost: x\r\n", &l).unwrap().is_none());
        let (head, end) = parse_head(b"POST /a?b=1 HTTP/1.1\r\nContent-Length: 3\r\n\r\nabc", &l).unwrap().unwrap();
        assert_eq!((head.method.as_str(), head.url.as_str(), head.path(), end), ("POST", "/a?b=1", "/a", 43));
        assert_eq!(head.header("content-length"), Some("3"));
        assert_eq!(parse_head(b"\x00\x01garbage\r\n\r\n", &l).unwrap_err().0, Some(400));
        let many: String = (0..100).map(|i| format!("X-{i}: v\r\n")).collect();
        let text = format!("GET / HTTP/1.1\r\n{many}\r\n");
        assert_eq!(parse_head(text.as_bytes(), &l).unwrap_err().0, Some(431));
    }

    #[test]
    fn query_strings_are_decoded() {
        let q = query("/api/generate?style=Happy&style_to=&gamma=1.5&x=a%20b+c&bad=%zz&end=%4");
        assert_eq!(q[0], ("style".into(), "Happy".into()));
        assert_eq!(q[1], ("style_to".into(), String::new()));
        assert_eq!(q[3], ("x".into(), "a b c".into()));
        assert_eq!(q[4], ("bad".into(), "%zz".into()));
        assert_eq!(q[5], ("end".into(), "%4".into()));
        assert!(query("/").is_empty());
    }
}
