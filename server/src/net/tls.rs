//! TLS on both listeners (rustls with the ring provider, no OpenSSL): `tls://` for the raw
//! framed transport, HTTPS and `wss://` on the HTTP listener. The certificate chain and key
//! are PEM files, read at start and again on SIGHUP; a connection keeps the configuration it
//! was accepted with, so a reload drops no session, and a reload that fails keeps the old
//! certificate (and says why).

use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

use rustls::ServerConfig;
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};
use thiserror::Error;
use tokio_rustls::TlsAcceptor;

/// Why a certificate or key could not be used.
#[derive(Debug, Error)]
pub enum TlsError {
    #[error("{path}: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{0}: no PEM certificate in the file")]
    NoCertificate(PathBuf),
    #[error("{0}: no PEM private key in the file (PKCS#8, PKCS#1 or SEC1)")]
    NoKey(PathBuf),
    #[error("{cert} with {key}: {reason}")]
    Unusable {
        cert: PathBuf,
        key: PathBuf,
        reason: String,
    },
}

/// The two listeners' acceptors, replaced whole on reload.
#[derive(Clone)]
struct Acceptors {
    tcp: TlsAcceptor,
    http: TlsAcceptor,
}

/// The certificate files and the acceptors made from them.
pub struct TlsSource {
    cert: PathBuf,
    key: PathBuf,
    current: RwLock<Acceptors>,
}

impl std::fmt::Debug for TlsSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlsSource")
            .field("cert", &self.cert)
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

impl TlsSource {
    /// Reads and checks the certificate chain and key (the key must match the first
    /// certificate).
    pub fn load(cert: &Path, key: &Path) -> Result<Self, TlsError> {
        let acceptors = acceptors(cert, key)?;
        Ok(Self {
            cert: cert.to_path_buf(),
            key: key.to_path_buf(),
            current: RwLock::new(acceptors),
        })
    }

    /// Reads the files again; on failure the acceptors in use stay.
    pub fn reload(&self) -> Result<(), TlsError> {
        let fresh = acceptors(&self.cert, &self.key)?;
        *self.current.write().unwrap_or_else(|e| e.into_inner()) = fresh;
        Ok(())
    }

    /// The acceptor for the raw transport (no ALPN).
    pub(crate) fn tcp(&self) -> TlsAcceptor {
        self.read().tcp
    }

    /// The acceptor for HTTP (ALPN `http/1.1`: the listener speaks HTTP/1.1 only).
    pub(crate) fn http(&self) -> TlsAcceptor {
        self.read().http
    }

    fn read(&self) -> Acceptors {
        // A poisoned lock means a panic while swapping two Arcs; the value is still whole.
        self.current
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

fn acceptors(cert: &Path, key: &Path) -> Result<Acceptors, TlsError> {
    let read_error = |path: &Path, e: rustls_pki_types::pem::Error| TlsError::Read {
        path: path.to_path_buf(),
        reason: match e {
            rustls_pki_types::pem::Error::Io(io) => io.to_string(),
            other => format!("not valid PEM ({other})"),
        },
    };
    let chain = CertificateDer::pem_file_iter(cert)
        .map_err(|e| read_error(cert, e))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| read_error(cert, e))?;
    if chain.is_empty() {
        return Err(TlsError::NoCertificate(cert.to_path_buf()));
    }
    let private_key = PrivateKeyDer::from_pem_file(key).map_err(|e| match e {
        rustls_pki_types::pem::Error::NoItemsFound => TlsError::NoKey(key.to_path_buf()),
        other => read_error(key, other),
    })?;
    let unusable = |e: rustls::Error| TlsError::Unusable {
        cert: cert.to_path_buf(),
        key: key.to_path_buf(),
        reason: e.to_string(),
    };
    let config = ServerConfig::builder_with_provider(Arc::new(provider()))
        .with_safe_default_protocol_versions()
        .map_err(unusable)?
        .with_no_client_auth()
        .with_single_cert(chain, private_key)
        .map_err(unusable)?;
    let mut http = config.clone();
    http.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Acceptors {
        tcp: TlsAcceptor::from(Arc::new(config)),
        http: TlsAcceptor::from(Arc::new(http)),
    })
}

/// ring, for the build: aws-lc-rs (rustls' default, with post-quantum key exchange) would add
/// a long C build to every CI run. rustls deprecates ring's provider for the missing
/// post-quantum groups only; X25519 and the P-curves remain.
#[allow(deprecated)]
fn provider() -> rustls::crypto::CryptoProvider {
    rustls::crypto::ring::default_provider()
}

/// The TLS handshake of a connection just accepted, within the handshake timeout; `None`
/// (logged and counted) if it fails or stalls: the connection is then dropped.
pub(crate) async fn accept<S>(
    acceptor: TlsAcceptor,
    stream: S,
    state: &super::ServerState,
    peer: std::net::SocketAddr,
) -> Option<tokio_rustls::server::TlsStream<S>>
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin,
{
    let outcome =
        tokio::time::timeout(state.limits.handshake_timeout, acceptor.accept(stream)).await;
    let reason = match outcome {
        Ok(Ok(tls)) => return Some(tls),
        Ok(Err(e)) => e.to_string(),
        Err(_) => "timed out".to_owned(),
    };
    tracing::debug!(%peer, "TLS handshake failed: {reason}");
    state.metrics.tls_handshake_failed();
    None
}

/// Reloads `source` on every SIGHUP until the process ends (Unix; elsewhere nothing). The
/// handler is installed before this returns, so a SIGHUP sent once the server has announced
/// itself cannot take SIGHUP's default action (exit). Call within the runtime.
pub fn reload_on_hangup(source: Arc<TlsSource>) {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let mut hangups = match signal(SignalKind::hangup()) {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("cannot watch SIGHUP, TLS files will not be reloaded: {e}");
                return;
            }
        };
        tokio::spawn(async move {
            while hangups.recv().await.is_some() {
                match source.reload() {
                    Ok(()) => {
                        tracing::info!(cert = %source.cert.display(), "TLS certificate reloaded");
                    }
                    Err(e) => {
                        tracing::error!("TLS reload failed, keeping the old certificate: {e}");
                    }
                }
            }
        });
    }
    #[cfg(not(unix))]
    drop(source);
}
