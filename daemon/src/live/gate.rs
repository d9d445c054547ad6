//! The door of the live server: listens on the `--foxglove` address, reads each client's HTTP
//! upgrade request, checks its `Host` (as the API does, against DNS rebinding) and the bearer
//! token when one is set (in constant time), and relays the admitted connection
//! byte for byte to the SDK's server on its loopback port (the handshake included, so the
//! WebSocket subprotocol is negotiated with the SDK itself).
//!
//! The SDK speaks the Foxglove WebSocket protocol under the names `foxglove.sdk.v1` and
//! `foxglove.sdk.v1.1`; older clients (the `@foxglove/ws-protocol` library, Lichtblick) offer
//! only its first name, [`LEGACY_SUBPROTOCOL`], for the same messages. For a client offering
//! that one alone, the gate asks the SDK for `foxglove.sdk.v1` and answers the client with the
//! name it offered ([`translate_offer`], [`translate_answer`]).
//!
//! Foxglove's app opens a WebSocket from the browser, which cannot set headers: the token comes
//! as `?token=` in the URL (percent-decoded), or as `Authorization: Bearer` from other clients.
//! `Origin` is not checked: Foxglove's app is a page of its own site, and the server only
//! publishes (a token keeps other pages out).

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use crate::access::{self, HostRules};

/// Longest request head accepted, bytes.
pub const MAX_HEAD: usize = 8 * 1024;
/// Time a client has to send its request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(10);
/// Connections relayed at once (admitted ones only); more are refused with 503.
pub const MAX_CLIENTS: usize = 64;
/// Connections whose request head is being read at once, before admission; more are refused
/// with 503. Each waits at most [`HEAD_TIMEOUT`], and never holds one of the
/// [`MAX_CLIENTS`] slots.
pub const MAX_PENDING_HEADS: usize = 256;
/// The Foxglove WebSocket protocol's first subprotocol name, which the SDK does not know.
pub const LEGACY_SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The SDK's name for the same protocol.
pub const SDK_SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// Longest response head read from the SDK, bytes.
const MAX_ANSWER_HEAD: usize = 4 * 1024;

/// Why a request was not admitted, as an HTTP status and a sentence.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{status} {message}")]
pub struct Refusal {
    /// HTTP status code.
    pub status: u16,
    /// What was wrong.
    pub message: String,
}

impl Refusal {
    fn new(status: u16, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }

    /// The HTTP response that carries the refusal.
    pub fn response(&self) -> String {
        let reason = match self.status {
            400 => "Bad Request",
            401 => "Unauthorized",
            421 => "Misdirected Request",
            408 => "Request Timeout",
            431 => "Request Header Fields Too Large",
            _ => "Service Unavailable",
        };
        let body = format!("{}\n", self.message);
        format!(
            "HTTP/1.1 {} {reason}\r\ncontent-type: text/plain; charset=utf-8\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
            self.status,
            body.len()
        )
    }
}

/// Length of the request head in `buf` (through the blank line), once it is all there.
pub fn head_len(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// Checks a complete request head: it must parse as HTTP/1.1, name this server in `Host`
/// (`hosts`) and, when `token` is set, carry it as `Authorization: Bearer` or as `token=` in
/// the query.
pub fn admit(head: &[u8], token: Option<&str>, hosts: &HostRules) -> Result<(), Refusal> {
    let mut headers = [httparse::EMPTY_HEADER; 64];
    let mut request = httparse::Request::new(&mut headers);
    match request.parse(head) {
        Ok(httparse::Status::Complete(_)) => {}
        Ok(httparse::Status::Partial) => return Err(Refusal::new(400, "incomplete request head")),
        Err(error) => return Err(Refusal::new(400, format!("malformed request: {error}"))),
    }
    let header = |name: &str| {
        request
            .headers
            .iter()
            .find(|h| h.name.eq_ignore_ascii_case(name))
            .and_then(|h| std::str::from_utf8(h.value).ok())
    };
    let host_lines = request
        .headers
        .iter()
        .filter(|h| h.name.eq_ignore_ascii_case("host"));
    hosts
        .check_hosts(host_lines.map(|h| h.value))
        .map_err(|denied| Refusal::new(denied.status(), denied.to_string()))?;
    let Some(expected) = token else {
        return Ok(());
    };
    let bearer = header("authorization")
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    let query = request
        .path
        .and_then(|path| path.split_once('?'))
        .and_then(|(_, query)| access::query_token(query));
    if bearer
        .or(query)
        .is_some_and(|given| access::token_matches(expected, &given))
    {
        Ok(())
    } else {
        Err(Refusal::new(
            401,
            "missing or wrong token: connect to ws://HOST:PORT/?token=TOKEN",
        ))
    }
}

/// True for a `Sec-WebSocket-Protocol` header line (any case).
fn is_protocol_line(line: &[u8]) -> bool {
    const NAME: &[u8] = b"sec-websocket-protocol:";
    line.len() >= NAME.len() && line[..NAME.len()].eq_ignore_ascii_case(NAME)
}

/// The subprotocols offered in request head `head` (every `Sec-WebSocket-Protocol` line,
/// comma-separated, trimmed).
fn offered(head: &[u8]) -> Vec<String> {
    head.split(|&b| b == b'\n')
        .filter(|line| is_protocol_line(line))
        .filter_map(|line| std::str::from_utf8(line).ok())
        .filter_map(|line| line.split_once(':'))
        .flat_map(|(_, value)| value.split(','))
        .map(|name| name.trim().to_string())
        .filter(|name| !name.is_empty())
        .collect()
}

/// `head` with its `Sec-WebSocket-Protocol` lines replaced by one offering `name`.
fn replace_protocol(head: &[u8], name: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(head.len() + 32);
    let mut replaced = false;
    for line in head.split_inclusive(|&b| b == b'\n') {
        if is_protocol_line(line) {
            if !replaced {
                out.extend_from_slice(format!("Sec-WebSocket-Protocol: {name}\r\n").as_bytes());
                replaced = true;
            }
        } else {
            out.extend_from_slice(line);
        }
    }
    out
}

/// For a request head offering [`LEGACY_SUBPROTOCOL`] and none of the SDK's names: the head
/// to send the SDK instead, offering [`SDK_SUBPROTOCOL`]. `None` when the head goes as it is.
pub fn translate_offer(head: &[u8]) -> Option<Vec<u8>> {
    let offered = offered(head);
    let legacy = offered.iter().any(|p| p == LEGACY_SUBPROTOCOL);
    let sdk = offered.iter().any(|p| p.starts_with("foxglove.sdk."));
    (legacy && !sdk).then(|| replace_protocol(head, SDK_SUBPROTOCOL))
}

/// The SDK's response head `head` to a translated offer, as the client expects it: the
/// subprotocol it accepted named [`LEGACY_SUBPROTOCOL`].
pub fn translate_answer(head: &[u8]) -> Vec<u8> {
    if offered(head).iter().any(|p| p == SDK_SUBPROTOCOL) {
        replace_protocol(head, LEGACY_SUBPROTOCOL)
    } else {
        head.to_vec()
    }
}

/// Accepts clients on `listener` and relays those admitted (by `token` and `hosts`) to
/// `upstream`, until dropped.
pub async fn serve(
    listener: TcpListener,
    upstream: SocketAddr,
    token: Option<Arc<str>>,
    hosts: Arc<HostRules>,
) {
    let slots = Arc::new(Semaphore::new(MAX_CLIENTS));
    let heads = Arc::new(Semaphore::new(MAX_PENDING_HEADS));
    loop {
        let (client, peer) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(error) => {
                tracing::warn!(%error, "Foxglove server: accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let head_slot = heads.clone().try_acquire_owned();
        let (slots, token, hosts) = (slots.clone(), token.clone(), hosts.clone());
        tokio::spawn(async move {
            let result = match head_slot {
                Ok(head_slot) => {
                    relay(
                        client,
                        upstream,
                        token.as_deref(),
                        &hosts,
                        head_slot,
                        &slots,
                    )
                    .await
                }
                Err(_) => {
                    let busy = format!(
                        "{MAX_PENDING_HEADS} Foxglove connections waiting to be admitted at most"
                    );
                    refuse(client, &Refusal::new(503, busy)).await
                }
            };
            match result {
                Ok(()) => tracing::debug!(%peer, "Foxglove client gone"),
                Err(error) => tracing::info!(%peer, %error, "Foxglove client refused or dropped"),
            }
        });
    }
}

/// Why a relayed connection ended early.
#[derive(Debug, thiserror::Error)]
enum RelayError {
    #[error("refused: {0}")]
    Refused(Refusal),
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

async fn refuse(mut client: TcpStream, refusal: &Refusal) -> Result<(), RelayError> {
    client.write_all(refusal.response().as_bytes()).await?;
    client.shutdown().await?;
    Err(RelayError::Refused(refusal.clone()))
}

/// Reads until the request head is complete; returns what was read (the head, and any bytes
/// the client sent after it) and the head's length. A head too long or too slow is refused.
async fn read_head(client: &mut TcpStream) -> Result<(Vec<u8>, usize), RelayError> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    let read = async {
        loop {
            if let Some(end) = head_len(&buf) {
                return Ok(end);
            }
            if buf.len() >= MAX_HEAD {
                return Err(RelayError::Refused(Refusal::new(
                    431,
                    format!("request head longer than {MAX_HEAD} bytes"),
                )));
            }
            let n = client.read(&mut chunk).await?;
            if n == 0 {
                return Err(std::io::Error::from(std::io::ErrorKind::UnexpectedEof).into());
            }
            buf.extend_from_slice(&chunk[..n]);
        }
    };
    let end = tokio::time::timeout(HEAD_TIMEOUT, read)
        .await
        .map_err(|_| {
            RelayError::Refused(Refusal::new(
                408,
                format!(
                    "no complete request head within {} s",
                    HEAD_TIMEOUT.as_secs()
                ),
            ))
        })??;
    Ok((buf, end))
}

/// Reads and checks the client's head under `head_slot`; once admitted, trades it for one of
/// the `slots` and relays.
async fn relay(
    mut client: TcpStream,
    upstream: SocketAddr,
    token: Option<&str>,
    hosts: &HostRules,
    head_slot: OwnedSemaphorePermit,
    slots: &Arc<Semaphore>,
) -> Result<(), RelayError> {
    let admitted = read_head(&mut client).await.and_then(|(head, end)| {
        admit(&head[..end], token, hosts).map_err(RelayError::Refused)?;
        let slot = slots.clone().try_acquire_owned().map_err(|_| {
            RelayError::Refused(Refusal::new(
                503,
                format!("{MAX_CLIENTS} Foxglove clients at most"),
            ))
        })?;
        Ok((head, end, slot))
    });
    drop(head_slot);
    let (head, end, _slot) = match admitted {
        Ok(admitted) => admitted,
        Err(RelayError::Refused(refusal)) => return refuse(client, &refusal).await,
        Err(error) => return Err(error),
    };
    let mut server = TcpStream::connect(upstream).await?;
    client.set_nodelay(true)?;
    server.set_nodelay(true)?;
    match translate_offer(&head[..end]) {
        None => server.write_all(&head).await?,
        Some(translated) => {
            server.write_all(&translated).await?;
            server.write_all(&head[end..]).await?;
            let (answer, answer_end) = read_answer(&mut server).await?;
            client
                .write_all(&translate_answer(&answer[..answer_end]))
                .await?;
            client.write_all(&answer[answer_end..]).await?;
        }
    }
    tokio::io::copy_bidirectional(&mut client, &mut server).await?;
    Ok(())
}

/// Reads the SDK's response head (the SDK is local: no timeout beyond its own).
async fn read_answer(server: &mut TcpStream) -> Result<(Vec<u8>, usize), RelayError> {
    let mut buf = Vec::with_capacity(512);
    let mut chunk = [0u8; 512];
    loop {
        if let Some(end) = head_len(&buf) {
            return Ok((buf, end));
        }
        if buf.len() >= MAX_ANSWER_HEAD {
            return Err(std::io::Error::other("the SDK's response head is too long").into());
        }
        let n = server.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::Error::from(std::io::ErrorKind::UnexpectedEof).into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hosts() -> HostRules {
        HostRules::new("127.0.0.1:8765".parse().unwrap(), &[])
    }

    const UPGRADE: &str = "GET /?token=s3cret HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n";

    #[test]
    fn the_head_ends_at_the_blank_line() {
        assert_eq!(
            head_len(b"GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n"),
            None
        );
        assert_eq!(head_len(b"GET / HTTP/1.1\r\n\r\nrest"), Some(18));
    }

    #[test]
    fn without_a_token_any_well_formed_request_is_admitted() {
        assert_eq!(admit(UPGRADE.as_bytes(), None, &hosts()), Ok(()));
    }

    #[test]
    fn the_token_is_taken_from_the_query_or_the_bearer_header() {
        assert_eq!(admit(UPGRADE.as_bytes(), Some("s3cret"), &hosts()), Ok(()));
        let bearer =
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nAuthorization: Bearer s3cret\r\n\r\n";
        assert_eq!(admit(bearer.as_bytes(), Some("s3cret"), &hosts()), Ok(()));
        let other = "GET /?a=1&token=s3cret&b=2 HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n";
        assert_eq!(admit(other.as_bytes(), Some("s3cret"), &hosts()), Ok(()));
    }

    #[test]
    fn a_missing_or_wrong_token_is_refused_with_401() {
        for head in [
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n",
            "GET /?token=guess HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n",
            "GET /?token=s3cretX HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n",
            "GET / HTTP/1.1\r\nHost: localhost:8765\r\nAuthorization: Basic s3cret\r\n\r\n",
        ] {
            let refusal = admit(head.as_bytes(), Some("s3cret"), &hosts()).unwrap_err();
            assert_eq!(refusal.status, 401, "{head:?}");
            assert!(
                refusal
                    .response()
                    .starts_with("HTTP/1.1 401 Unauthorized\r\n")
            );
            assert!(refusal.response().ends_with("?token=TOKEN\n"));
        }
    }

    #[test]
    fn a_percent_encoded_token_is_decoded() {
        let token = "a+b/c= d";
        let head = "GET /?token=a%2Bb%2Fc%3D%20d HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n";
        assert_eq!(admit(head.as_bytes(), Some(token), &hosts()), Ok(()));
        let plus = "GET /?token=a+b/c=+d HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n";
        assert_eq!(
            admit(plus.as_bytes(), Some(token), &hosts())
                .unwrap_err()
                .status,
            401
        );
    }

    #[test]
    fn a_foreign_host_is_refused_with_421() {
        let head = "GET /?token=s3cret HTTP/1.1\r\nHost: evil.example:8765\r\n\r\n";
        let refusal = admit(head.as_bytes(), Some("s3cret"), &hosts()).unwrap_err();
        assert_eq!(refusal.status, 421);
        assert!(
            refusal
                .response()
                .starts_with("HTTP/1.1 421 Misdirected Request\r\n")
        );
        assert!(refusal.message.contains("--allowed-host"), "{refusal}");
        let head = "GET / HTTP/1.1\r\n\r\n";
        assert_eq!(
            admit(head.as_bytes(), None, &hosts()).unwrap_err().status,
            400
        );
        let two = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nHost: evil.example\r\n\r\n";
        assert_eq!(
            admit(two.as_bytes(), None, &hosts()).unwrap_err().status,
            400
        );
    }

    #[test]
    fn an_offer_of_the_legacy_subprotocol_alone_is_translated_both_ways() {
        let legacy = UPGRADE.replace("foxglove.sdk.v1", "foxglove.websocket.v1");
        let translated = translate_offer(legacy.as_bytes()).expect("translated");
        assert_eq!(String::from_utf8(translated).unwrap(), UPGRADE);
        // Listed with others, or in lower case, on two lines: one line offering the SDK's name.
        let mixed = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nsec-websocket-protocol: x.v2, foxglove.websocket.v1\r\nSec-WebSocket-Protocol: y\r\n\r\n";
        assert_eq!(
            String::from_utf8(translate_offer(mixed.as_bytes()).unwrap()).unwrap(),
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        );
        let answer = "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\nupgrade: websocket\r\n\r\n";
        assert_eq!(
            String::from_utf8(translate_answer(answer.as_bytes())).unwrap(),
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\nupgrade: websocket\r\n\r\n"
        );
        let refused = "HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n";
        assert_eq!(translate_answer(refused.as_bytes()), refused.as_bytes());
    }

    #[test]
    fn an_offer_naming_the_sdk_goes_as_it_is() {
        assert_eq!(translate_offer(UPGRADE.as_bytes()), None);
        let both = UPGRADE.replace(
            "foxglove.sdk.v1",
            "foxglove.websocket.v1, foxglove.sdk.v1.1",
        );
        assert_eq!(translate_offer(both.as_bytes()), None);
        let none = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n";
        assert_eq!(translate_offer(none.as_bytes()), None);
    }

    #[test]
    fn garbage_is_refused_with_400_and_the_reason() {
        let refusal = admit(b"\x16\x03\x01 not http\r\n\r\n", None, &hosts()).unwrap_err();
        assert_eq!(refusal.status, 400);
        assert!(
            refusal.message.starts_with("malformed request"),
            "{refusal}"
        );
    }
}
