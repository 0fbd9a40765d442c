//! Server addresses as the probe and app accept them: `tcp://HOST:PORT` (or a bare
//! `HOST:PORT`, what people type first) for the raw framed transport, `ws://HOST:PORT/PATH` for
//! WebSocket. TLS (`wss://`) is not supported.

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
    /// `HOST:PORT`.
    pub host_port: String,
    /// The full URL as given (the WebSocket request target).
    pub url: String,
}

impl Endpoint {
    pub fn parse(url: &str) -> Result<Self, ConnError> {
        let bad = || ConnError::BadUrl(url.to_owned());
        let (kind, rest) = if let Some(rest) = url.strip_prefix("tcp://") {
            (TransportKind::Tcp, rest)
        } else if let Some(rest) = url.strip_prefix("ws://") {
            (TransportKind::WebSocket, rest)
        } else if !url.contains("://") {
            (TransportKind::Tcp, url)
        } else {
            return Err(bad());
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
            host_port: host_port.to_owned(),
            url,
        })
    }

    /// What `TcpStream::connect` takes.
    pub fn authority(&self) -> &str {
        &self.host_port
    }
}
