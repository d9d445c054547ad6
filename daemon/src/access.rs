//! Who may talk to the daemon: the names it answers to (the `Host` check against DNS
//! rebinding), the origins that may change things (the check against cross-site request
//! forgery) and the bearer token, compared in constant time. The HTTP API and the Foxglove gate
//! both use these rules; `docs/API.md` ("Security") states them.

use std::net::{IpAddr, SocketAddr};
use std::str::FromStr;

use axum::http::Uri;
use axum::http::uri::Authority;
use subtle::ConstantTimeEq;

/// Ports a `Host` without a port may stand for: HTTP's and HTTPS's defaults (behind a TLS
/// proxy the daemon cannot tell which scheme the browser used).
const DEFAULT_PORTS: [u16; 2] = [80, 443];

/// Why a request was refused, with the HTTP status it gets.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Denied {
    /// No `Host` header (HTTP/1.1 requires one).
    #[error("the request has no Host header")]
    NoHost,
    /// More than one `Host` header (only one may name the daemon).
    #[error("the request has {0} Host headers; send exactly one")]
    ManyHosts(usize),
    /// A `Host` header that is not `NAME[:PORT]`.
    #[error("Host `{0}` is not a host name with an optional port")]
    BadHost(String),
    /// A `Host` this daemon does not answer to (a DNS rebinding attempt, or a name to add).
    #[error(
        "Host `{0}` is not a name of this daemon; start waylinkd with --allowed-host NAME to add one"
    )]
    ForeignHost(String),
    /// A state-changing request from a page of another origin.
    #[error(
        "Origin `{0}` is not one of this daemon's origins: a page of another site may not change anything"
    )]
    ForeignOrigin(String),
    /// A state-changing request a browser marked as cross-site.
    #[error("Sec-Fetch-Site is cross-site: a page of another site may not change anything")]
    CrossSite,
    /// The bearer token is missing or wrong.
    #[error("missing or wrong bearer token")]
    Token,
}

impl Denied {
    /// The HTTP status of the refusal: 400, 421 (Misdirected Request), 403 or 401.
    pub fn status(&self) -> u16 {
        match self {
            Self::NoHost | Self::ManyHosts(_) | Self::BadHost(_) => 400,
            Self::ForeignHost(_) => 421,
            Self::ForeignOrigin(_) | Self::CrossSite => 403,
            Self::Token => 401,
        }
    }
}

/// A name the daemon answers to: a host name or IP literal (IPv6 in brackets), and a port
/// unless it is the listen port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AllowedHost {
    name: String,
    port: Option<u16>,
}

/// Why an `--allowed-host` value does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not NAME or NAME:PORT (a port 1 to 65535, an IPv6 address in brackets)")]
pub struct InvalidHost(String);

impl FromStr for AllowedHost {
    type Err = InvalidHost;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let (name, port) = split_authority(text).ok_or_else(|| InvalidHost(text.to_string()))?;
        Ok(Self { name, port })
    }
}

/// `NAME[:PORT]` as a lowercase name and the port, if it is one (no user info, no path).
fn split_authority(text: &str) -> Option<(String, Option<u16>)> {
    let authority = Authority::from_str(text).ok()?;
    if authority.as_str() != text || text.contains('@') || authority.host().is_empty() {
        return None;
    }
    // What follows the host is nothing or `:PORT`, PORT 1 to 65535 (`Authority` takes any
    // digits, and gives no port for one out of range).
    let port = match &text[authority.host().len()..] {
        "" => None,
        rest => Some(
            rest.strip_prefix(':')?
                .parse::<u16>()
                .ok()
                .filter(|p| *p > 0)?,
        ),
    };
    Some((authority.host().to_ascii_lowercase(), port))
}

/// The `Host` and `Origin` rules of one listener.
#[derive(Debug, Clone)]
pub struct HostRules {
    /// Names and the port each is reached on.
    names: Vec<(String, u16)>,
    /// On a wildcard listen address: any IP literal with this port.
    any_ip: Option<u16>,
}

impl HostRules {
    /// The rules of a listener on `listen`: on a loopback address `localhost`, `127.0.0.1` and
    /// `[::1]`; on another address that address (on a wildcard one, any IP literal, and the
    /// loopback names); always the `allowed` names. Each with the listen port unless it names
    /// its own.
    pub fn new(listen: SocketAddr, allowed: &[AllowedHost]) -> Self {
        let port = listen.port();
        let ip = listen.ip();
        let mut names: Vec<(String, u16)> = Vec::new();
        if ip.is_loopback() || ip.is_unspecified() {
            for name in ["localhost", "127.0.0.1", "[::1]"] {
                names.push((name.to_string(), port));
            }
        } else {
            names.push((ip_literal(ip), port));
        }
        names.extend(
            allowed
                .iter()
                .map(|host| (host.name.clone(), host.port.unwrap_or(port))),
        );
        Self {
            names,
            any_ip: ip.is_unspecified().then_some(port),
        }
    }

    fn knows(&self, name: &str, ports: &[u16]) -> bool {
        self.names
            .iter()
            .any(|(known, port)| known == name && ports.contains(port))
            || self.any_ip.is_some_and(|port| {
                ports.contains(&port)
                    && IpAddr::from_str(name.trim_start_matches('[').trim_end_matches(']')).is_ok()
            })
    }

    /// Checks the `Host` header: it must name this daemon (a `Host` without a port stands for
    /// port 80 or 443).
    pub fn check_host(&self, host: Option<&str>) -> Result<(), Denied> {
        let host = host.ok_or(Denied::NoHost)?;
        let (name, port) = split_authority(host).ok_or_else(|| Denied::BadHost(host.into()))?;
        let ports = port.map_or(DEFAULT_PORTS.to_vec(), |port| vec![port]);
        if self.knows(&name, &ports) {
            Ok(())
        } else {
            Err(Denied::ForeignHost(host.into()))
        }
    }

    /// Checks the `Host` headers of a request, as they came: exactly one, and it must name
    /// this daemon ([`Self::check_host`]).
    pub fn check_hosts<'a>(&self, hosts: impl IntoIterator<Item = &'a [u8]>) -> Result<(), Denied> {
        let hosts: Vec<&[u8]> = hosts.into_iter().collect();
        let host = match hosts.as_slice() {
            [] => None,
            [host] => Some(
                std::str::from_utf8(host)
                    .map_err(|_| Denied::BadHost(String::from_utf8_lossy(host).into_owned()))?,
            ),
            many => return Err(Denied::ManyHosts(many.len())),
        };
        self.check_host(host)
    }

    /// Checks a state-changing request (a method other than GET, HEAD and OPTIONS, or a
    /// WebSocket upgrade): an `Origin`, when present, must be `http://` or `https://` one of
    /// this daemon's names and ports, and `Sec-Fetch-Site` must not be `cross-site`. Requests
    /// without either header (curl, scripts) pass.
    pub fn check_origin(
        &self,
        origin: Option<&str>,
        fetch_site: Option<&str>,
    ) -> Result<(), Denied> {
        if fetch_site.is_some_and(|site| site.trim().eq_ignore_ascii_case("cross-site")) {
            return Err(Denied::CrossSite);
        }
        let Some(origin) = origin else {
            return Ok(());
        };
        let foreign = || Denied::ForeignOrigin(origin.into());
        let uri = Uri::from_str(origin).map_err(|_| foreign())?;
        let default = match uri.scheme_str() {
            Some("http") => 80,
            Some("https") => 443,
            _ => return Err(foreign()),
        };
        let authority = uri.authority().ok_or_else(foreign)?;
        if uri.path_and_query().is_some_and(|p| p.as_str() != "/") {
            return Err(foreign());
        }
        let (name, port) = split_authority(authority.as_str()).ok_or_else(foreign)?;
        if self.knows(&name, &[port.unwrap_or(default)]) {
            Ok(())
        } else {
            Err(foreign())
        }
    }
}

fn ip_literal(ip: IpAddr) -> String {
    match ip {
        IpAddr::V4(v4) => v4.to_string(),
        IpAddr::V6(v6) => format!("[{v6}]"),
    }
}

/// Whether `given` is the `expected` token, compared in constant time (only the length may
/// show).
pub fn token_matches(expected: &str, given: &str) -> bool {
    expected.as_bytes().ct_eq(given.as_bytes()).into()
}

/// The `token=` value of a query string, percent-decoded (`+` stays `+`, as
/// `encodeURIComponent` writes a space as `%20`); `None` if absent or not UTF-8.
pub fn query_token(query: &str) -> Option<String> {
    let value = query
        .split('&')
        .find_map(|pair| pair.strip_prefix("token="))?;
    percent_encoding::percent_decode_str(value)
        .decode_utf8()
        .ok()
        .map(|token| token.into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loopback() -> HostRules {
        HostRules::new("127.0.0.1:8080".parse().unwrap(), &[])
    }

    #[test]
    fn a_loopback_listener_answers_to_the_loopback_names_on_its_port() {
        let rules = loopback();
        for host in [
            "localhost:8080",
            "127.0.0.1:8080",
            "[::1]:8080",
            "LocalHost:8080",
        ] {
            assert_eq!(rules.check_host(Some(host)), Ok(()), "{host}");
        }
        for host in [
            "evil.example:8080",
            "localhost",
            "localhost:8081",
            "127.0.0.2:8080",
        ] {
            assert_eq!(
                rules.check_host(Some(host)),
                Err(Denied::ForeignHost(host.into())),
                "{host}"
            );
        }
        for host in ["user@localhost:8080", "localhost:8080/x", "", "localhost:"] {
            assert_eq!(
                rules.check_host(Some(host)),
                Err(Denied::BadHost(host.into()))
            );
        }
        assert_eq!(rules.check_host(None), Err(Denied::NoHost));
    }

    #[test]
    fn exactly_one_host_header_is_accepted() {
        let rules = loopback();
        let good: &[u8] = b"127.0.0.1:8080";
        assert_eq!(rules.check_hosts([good]), Ok(()));
        assert_eq!(
            rules.check_hosts([good, b"evil.example:8080"]),
            Err(Denied::ManyHosts(2))
        );
        assert_eq!(rules.check_hosts([good, good]), Err(Denied::ManyHosts(2)));
        assert_eq!(Denied::ManyHosts(2).status(), 400);
        assert_eq!(rules.check_hosts(std::iter::empty()), Err(Denied::NoHost));
        assert!(matches!(
            rules.check_hosts([b"\xff:8080".as_slice()]),
            Err(Denied::BadHost(_))
        ));
    }

    #[test]
    fn allowed_hosts_add_names_with_the_listen_port_or_their_own() {
        let allowed = [
            "robot.lan".parse().unwrap(),
            "proxy.example:443".parse().unwrap(),
        ];
        let rules = HostRules::new("127.0.0.1:8080".parse().unwrap(), &allowed);
        assert_eq!(rules.check_host(Some("robot.lan:8080")), Ok(()));
        assert_eq!(rules.check_host(Some("proxy.example")), Ok(()));
        assert_eq!(
            rules.check_origin(Some("https://proxy.example"), None),
            Ok(())
        );
        assert!(
            rules
                .check_origin(Some("http://proxy.example"), None)
                .is_err()
        );
        assert!("not a host/".parse::<AllowedHost>().is_err());
        for out_of_range in ["x:99999", "x:0", "x:", "[::1]:65536"] {
            let error = out_of_range.parse::<AllowedHost>().unwrap_err().to_string();
            assert!(
                error.contains("a port 1 to 65535"),
                "{out_of_range}: {error}"
            );
        }
        assert_eq!(
            "[::1]:65535".parse::<AllowedHost>(),
            Ok(AllowedHost {
                name: "[::1]".into(),
                port: Some(65535)
            })
        );
    }

    #[test]
    fn a_wildcard_listener_answers_to_ip_literals_but_not_to_other_names() {
        let rules = HostRules::new("0.0.0.0:8080".parse().unwrap(), &[]);
        assert_eq!(rules.check_host(Some("192.168.1.5:8080")), Ok(()));
        assert_eq!(rules.check_host(Some("[fe80::1]:8080")), Ok(()));
        assert!(rules.check_host(Some("evil.example:8080")).is_err());
        let rules = HostRules::new("192.168.1.5:8080".parse().unwrap(), &[]);
        assert_eq!(rules.check_host(Some("192.168.1.5:8080")), Ok(()));
        assert!(rules.check_host(Some("192.168.1.6:8080")).is_err());
    }

    #[test]
    fn only_the_daemons_own_origins_may_change_things() {
        let rules = loopback();
        assert_eq!(rules.check_origin(None, None), Ok(()));
        assert_eq!(
            rules.check_origin(Some("http://127.0.0.1:8080"), Some("same-origin")),
            Ok(())
        );
        assert_eq!(
            rules.check_origin(Some("http://localhost:8080"), None),
            Ok(())
        );
        for origin in [
            "https://evil.example",
            "http://localhost:3000",
            "null",
            "http://localhost",
        ] {
            assert_eq!(
                rules.check_origin(Some(origin), None),
                Err(Denied::ForeignOrigin(origin.into()))
            );
        }
        assert_eq!(
            rules.check_origin(None, Some("cross-site")),
            Err(Denied::CrossSite)
        );
    }

    #[test]
    fn query_tokens_are_percent_decoded_and_plus_stays_plus() {
        assert_eq!(
            query_token("a=1&token=a%2Bb%2Fc%3D%20d"),
            Some("a+b/c= d".into())
        );
        assert_eq!(query_token("token=a+b"), Some("a+b".into()));
        assert_eq!(query_token("tokens=x"), None);
        assert_eq!(query_token("token=%FF"), None);
        assert!(token_matches("s3cret", "s3cret"));
        assert!(!token_matches("s3cret", "s3cre"));
        assert!(!token_matches("s3cret", "s3creT"));
    }
}
