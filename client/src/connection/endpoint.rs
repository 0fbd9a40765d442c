//! Server addresses as the probe and app accept them: `tcp://HOST:PORT` (or a bare
//! `HOST:PORT`, what people type first) for the raw framed transport, `ws://HOST:PORT/PATH` for
//! WebSocket, and `tls://` and `wss://` for the same inside TLS.

use super::ConnError;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportKind {
    Tcp,
    WebSocket,
}

/// A parsed server address.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Endpoint {
    pub kind: TransportKind,
    /// Inside TLS (`tls://`, `wss://`).
    pub tls: bool,
    /// `HOST:PORT`.
    pub host_port: String,
    /// The full URL as given (the WebSocket request target).
    pub url: String,
}

impl Endpoint {
    pub fn parse(url: &str) -> Result<Self, ConnError> {
        let bad = || ConnError::BadUrl(url.to_owned());
        let schemes = [
            ("tcp://", TransportKind::Tcp, false),
            ("tls://", TransportKind::Tcp, true),
            ("ws://", TransportKind::WebSocket, false),
            ("wss://", TransportKind::WebSocket, true),
        ];
        let (kind, tls, rest) = match schemes
            .iter()
            .find_map(|&(scheme, kind, tls)| url.strip_prefix(scheme).map(|r| (kind, tls, r)))
        {
            Some(found) => found,
            None if !url.contains("://") => (TransportKind::Tcp, false, url),
            None => return Err(bad()),
        };
        let (host_port, path) = match rest.find('/') {
            Some(i) => rest.split_at(i),
            None => (rest, ""),
        };
        if kind == TransportKind::Tcp && !path.is_empty() && path != "/" {
            return Err(bad());
        }
        // HOST:PORT with a numeric port; IPv6 hosts come bracketed ("[::1]:7878").
        let (host, port) = host_port.rsplit_once(':').ok_or_else(bad)?;
        if host.is_empty() || port.parse::<u16>().is_err() {
            return Err(bad());
        }
        let url = match kind {
            TransportKind::WebSocket if path.is_empty() => format!("{url}/"),
            _ => url.to_owned(),
        };
        Ok(Self {
            kind,
            tls,
            host_port: host_port.to_owned(),
            url,
        })
    }

    /// What `TcpStream::connect` takes.
    pub fn authority(&self) -> &str {
        &self.host_port
    }

    /// The host a TLS certificate must name (IPv6 without its brackets).
    pub fn host(&self) -> &str {
        let host = self
            .host_port
            .rsplit_once(':')
            .map_or(self.host_port.as_str(), |(h, _)| h);
        host.trim_start_matches('[').trim_end_matches(']')
    }
}
