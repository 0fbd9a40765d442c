//! TLS for `tls://` and `wss://` (rustls with the ring provider). Whom to trust is one setting
//! per process, made once by the command line (`--ca FILE`, `--insecure`) before any
//! connection: the system's root certificates by default, or only the CA file given, or, for
//! development only, any certificate at all. A bad CA file is reported when the setting is
//! made, not at the first connect.

use std::path::{Path, PathBuf};
use std::pin::Pin;
use std::sync::{Arc, RwLock};
use std::task::{Context, Poll};

use rustls::ClientConfig;
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::{CryptoProvider, WebPkiSupportedAlgorithms};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use rustls_pki_types::pem::PemObject;
use thiserror::Error;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio_rustls::TlsConnector;

use super::counting::CountingStream;

/// Whom a client trusts.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Trust {
    /// The operating system's root certificates.
    #[default]
    System,
    /// Only the certificates in this PEM file (a private CA, or a self-signed server).
    CaFile(PathBuf),
    /// Any certificate: the link is encrypted but the server unauthenticated. Development only.
    Insecure,
}

/// Why a trust setting could not be made.
#[derive(Debug, Error)]
pub enum TrustError {
    #[error("--ca {path}: {reason}")]
    CaFile { path: PathBuf, reason: String },
    #[error(
        "no usable system root certificates ({0}); install the ca-certificates package or pass \
         --ca FILE"
    )]
    NoSystemRoots(String),
    #[error("TLS setup: {0}")]
    Config(String),
}

static CONFIG: RwLock<Option<Arc<ClientConfig>>> = RwLock::new(None);

/// Makes `trust` the process's setting for every later TLS connection.
pub fn set_trust(trust: &Trust) -> Result<(), TrustError> {
    let config = client_config(trust)?;
    if *trust == Trust::Insecure {
        tracing::warn!("--insecure: server certificates are not checked (development only)");
    }
    *CONFIG.write().unwrap_or_else(|e| e.into_inner()) = Some(config);
    Ok(())
}

/// The process's client configuration; the system roots unless [`set_trust`] said otherwise.
fn current() -> Result<Arc<ClientConfig>, TrustError> {
    if let Some(config) = CONFIG.read().unwrap_or_else(|e| e.into_inner()).as_ref() {
        return Ok(Arc::clone(config));
    }
    let config = client_config(&Trust::System)?;
    *CONFIG.write().unwrap_or_else(|e| e.into_inner()) = Some(Arc::clone(&config));
    Ok(config)
}

/// ring, as on the server: aws-lc-rs would add a long C build. rustls deprecates ring's
/// provider for the missing post-quantum groups only.
#[allow(deprecated)]
fn provider() -> Arc<CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

fn client_config(trust: &Trust) -> Result<Arc<ClientConfig>, TrustError> {
    let provider = provider();
    let builder = ClientConfig::builder_with_provider(Arc::clone(&provider))
        .with_safe_default_protocol_versions()
        .map_err(|e| TrustError::Config(e.to_string()))?;
    let config = match trust {
        Trust::Insecure => builder
            .dangerous()
            .with_custom_certificate_verifier(Arc::new(AnyCertificate(
                provider.signature_verification_algorithms,
            )))
            .with_no_client_auth(),
        Trust::System => builder
            .with_root_certificates(system_roots()?)
            .with_no_client_auth(),
        Trust::CaFile(path) => builder
            .with_root_certificates(ca_file(path)?)
            .with_no_client_auth(),
    };
    Ok(Arc::new(config))
}

fn system_roots() -> Result<rustls::RootCertStore, TrustError> {
    let found = rustls_native_certs::load_native_certs();
    let mut roots = rustls::RootCertStore::empty();
    let (added, _ignored) = roots.add_parsable_certificates(found.certs);
    if added == 0 {
        let why = found
            .errors
            .first()
            .map_or("none found".to_owned(), ToString::to_string);
        return Err(TrustError::NoSystemRoots(why));
    }
    Ok(roots)
}

fn ca_file(path: &Path) -> Result<rustls::RootCertStore, TrustError> {
    let bad = |reason: String| TrustError::CaFile {
        path: path.to_path_buf(),
        reason,
    };
    let certs = CertificateDer::pem_file_iter(path)
        .map_err(|e| bad(e.to_string()))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(format!("not valid PEM ({e})")))?;
    if certs.is_empty() {
        return Err(bad("no PEM certificate in the file".into()));
    }
    let mut roots = rustls::RootCertStore::empty();
    for cert in certs {
        roots
            .add(cert)
            .map_err(|e| bad(format!("unusable certificate ({e})")))?;
    }
    Ok(roots)
}

/// `--insecure`: accepts every certificate, still checking that the server holds its key.
#[derive(Debug)]
struct AnyCertificate(WebPkiSupportedAlgorithms);

impl ServerCertVerifier for AnyCertificate {
    fn verify_server_cert(
        &self,
        _end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        Ok(ServerCertVerified::assertion())
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &rustls::DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.0)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &rustls::DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.0)
    }

    fn supported_verify_schemes(&self) -> Vec<rustls::SignatureScheme> {
        self.0.supported_schemes()
    }
}

/// The socket under a connection: counted TCP, or TLS over counted TCP (so the counters see
/// what the link carried, records and handshake included).
pub(crate) enum Socket {
    Plain(CountingStream<TcpStream>),
    Tls(Box<tokio_rustls::client::TlsStream<CountingStream<TcpStream>>>),
}

/// Why a TLS session could not be opened.
#[derive(Debug, Error)]
pub enum TlsConnectError {
    #[error(transparent)]
    Trust(#[from] TrustError),
    #[error("{host:?} is not a name a certificate can carry")]
    BadName { host: String },
    #[error("TLS handshake with {host}: {reason}{hint}")]
    Handshake {
        host: String,
        reason: String,
        /// What to do about it, when the reason says.
        hint: &'static str,
    },
}

impl Socket {
    /// TLS over `stream` to `host`, verified by the process's trust setting.
    pub(crate) async fn tls(
        stream: CountingStream<TcpStream>,
        host: &str,
    ) -> Result<Self, TlsConnectError> {
        let name = ServerName::try_from(host.to_owned()).map_err(|_| TlsConnectError::BadName {
            host: host.to_owned(),
        })?;
        let connector = TlsConnector::from(current()?);
        let tls = connector.connect(name, stream).await.map_err(|e| {
            let reason = e.to_string();
            TlsConnectError::Handshake {
                host: host.to_owned(),
                hint: hint(&reason),
                reason,
            }
        })?;
        Ok(Socket::Tls(Box::new(tls)))
    }
}

/// Advice for the certificate failures people meet first. rustls names them in its errors'
/// text; webpki's own (such as `CaUsedAsEndEntity`) reach us only as text.
fn hint(reason: &str) -> &'static str {
    if reason.contains("CaUsedAsEndEntity") {
        " (the server's certificate is a CA certificate, as `openssl req -x509` makes by \
         default; make a leaf certificate, e.g. with -addext basicConstraints=critical,CA:FALSE, \
         and pass it or its CA with --ca FILE)"
    } else if reason.contains("UnknownIssuer") || reason.contains("unknown issuer") {
        " (a private or self-signed certificate needs --ca FILE)"
    } else if reason.contains("NotValidForName") || reason.contains("not valid for name") {
        " (connect by a name the certificate carries)"
    } else if reason.contains("Expired") || reason.contains("expired") {
        " (the certificate has expired, or this clock is wrong)"
    } else {
        ""
    }
}

impl AsyncRead for Socket {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        match self.get_mut() {
            Socket::Plain(s) => Pin::new(s).poll_read(cx, buf),
            Socket::Tls(s) => Pin::new(s.as_mut()).poll_read(cx, buf),
        }
    }
}

impl AsyncWrite for Socket {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        match self.get_mut() {
            Socket::Plain(s) => Pin::new(s).poll_write(cx, buf),
            Socket::Tls(s) => Pin::new(s.as_mut()).poll_write(cx, buf),
        }
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match self.get_mut() {
            Socket::Plain(s) => Pin::new(s).poll_flush(cx),
            Socket::Tls(s) => Pin::new(s.as_mut()).poll_flush(cx),
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        match self.get_mut() {
            Socket::Plain(s) => Pin::new(s).poll_shutdown(cx),
            Socket::Tls(s) => Pin::new(s.as_mut()).poll_shutdown(cx),
        }
    }
}
