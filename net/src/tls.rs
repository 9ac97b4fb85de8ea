//! TLS with rustls (ring): the server side of `serve --tls-cert FILE --tls-key FILE` and
//! the clients' `--ca-cert FILE`.
//!
//! Servers offer HTTP/1.1 only (ALPN `http/1.1`): both services speak HTTP/1.1 to their
//! clients, and one protocol keeps one set of limits ([`crate::Limits`]) true.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rustls::pki_types::pem::PemObject as _;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};

use crate::Error;

/// The server configuration from a PEM certificate chain (leaf first) and its PEM private
/// key (PKCS#8, PKCS#1 or SEC1).
pub fn server_config(cert: &Path, key: &Path) -> Result<Arc<rustls::ServerConfig>, Error> {
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert)
        .map_err(|e| Error::Tls(format!("--tls-cert {}: {e}", cert.display())))?
        .collect::<Result<_, _>>()
        .map_err(|e| Error::Tls(format!("--tls-cert {}: {e}", cert.display())))?;
    if chain.is_empty() {
        return Err(Error::Tls(format!(
            "--tls-cert {}: no PEM certificate in the file",
            cert.display()
        )));
    }
    let key = PrivateKeyDer::from_pem_file(key)
        .map_err(|e| Error::Tls(format!("--tls-key {}: {e}", key.display())))?;
    // ring, the provider reqwest's rustls uses too: one crypto library in the build, and
    // no C toolchain beyond the one ring needs. rustls deprecates it for lacking the
    // post-quantum key exchange, which the aws-lc-rs provider adds; see ARCHITECTURE.md.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| Error::Tls(format!("TLS: {e}")))?
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .map_err(|e| Error::Tls(format!("--tls-cert/--tls-key: {e}")))?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Arc::new(config))
}

/// The TLS flags of both `serve` commands (flattened into their arguments).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Flags {
    /// Serve https with this PEM certificate chain (leaf first); needs --tls-key.
    #[arg(long, value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
    /// A PEM CA certificate (or bundle) to trust, besides the public roots, for the https
    /// services this one calls (a coordinator's workers, a worker's coordinator).
    #[arg(long, value_name = "FILE")]
    pub ca_cert: Option<PathBuf>,
}

impl Flags {
    /// Reads every file given, so that a bad one is a usage error naming its flag; the
    /// certificate and key to serve with, when given.
    pub fn check(&self) -> Result<Option<(PathBuf, PathBuf)>, Error> {
        from_flags(self.tls_cert.as_deref(), self.tls_key.as_deref())?;
        if let Some(ca) = &self.ca_cert {
            let _readable = client_builder(Some(ca))?;
        }
        Ok(self.tls_cert.clone().zip(self.tls_key.clone()))
    }

    /// `https` with a certificate, else `http`.
    pub fn scheme(&self) -> &'static str {
        if self.tls_cert.is_some() {
            "https"
        } else {
            "http"
        }
    }
}

/// Both flags or neither: `Some` server configuration when both are given.
pub fn from_flags(
    cert: Option<&Path>,
    key: Option<&Path>,
) -> Result<Option<Arc<rustls::ServerConfig>>, Error> {
    match (cert, key) {
        (Some(c), Some(k)) => server_config(c, k).map(Some),
        (None, None) => Ok(None),
        (Some(_), None) => Err(Error::Tls("--tls-cert needs --tls-key".to_owned())),
        (None, Some(_)) => Err(Error::Tls("--tls-key needs --tls-cert".to_owned())),
    }
}

/// A client builder that speaks `https` with rustls, trusting the public web roots and,
/// with `ca`, the certificates of that PEM file too (a private CA or a self-signed
/// server certificate).
pub fn client_builder(ca: Option<&Path>) -> Result<reqwest::ClientBuilder, Error> {
    let mut builder = reqwest::Client::builder().use_rustls_tls();
    if let Some(path) = ca {
        let pem = std::fs::read(path)
            .map_err(|e| Error::Tls(format!("--ca-cert {}: {e}", path.display())))?;
        let certs = reqwest::Certificate::from_pem_bundle(&pem)
            .map_err(|e| Error::Tls(format!("--ca-cert {}: {e}", path.display())))?;
        if certs.is_empty() {
            return Err(Error::Tls(format!(
                "--ca-cert {}: no PEM certificate in the file",
                path.display()
            )));
        }
        for c in certs {
            builder = builder.add_root_certificate(c);
        }
    }
    Ok(builder)
}
