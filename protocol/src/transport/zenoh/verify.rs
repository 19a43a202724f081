//! A member's own certificate checked the way its peers will check it, before it starts:
//! with rustls' own WebPKI verifiers (the ones zenoh's TLS link runs at every handshake) and
//! the swarm CA as the only root, as a client certificate (what a listening peer checks) and
//! as a server certificate for the name `member-<id>` (what a connecting peer checks, minus
//! the host name, which depends on the address it dials), and its private key matched
//! against the certificate. A rover whose certificate its peers would refuse thus says so
//! at start, naming the reason, instead of running alone while they log handshake errors.

use std::sync::Arc;

use rustls::client::WebPkiServerVerifier;
use rustls::client::danger::ServerCertVerifier;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, ServerName, UnixTime};
use rustls::server::WebPkiClientVerifier;
use rustls::sign::CertifiedKey;
use rustls::{CertificateError, RootCertStore};

use super::tls::common_name;

/// Why a member's certificate or key would be refused; the text says what a peer would do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChainError {
    #[error("holds no readable PEM certificate: {0}")]
    CertPem(String),
    #[error("the CA certificate is not usable as a trust anchor: {0}")]
    Anchor(String),
    #[error("holds no readable PEM private key: {0}")]
    KeyPem(String),
    #[error("is not signed by the swarm CA of tls.ca: every peer would refuse it (UnknownIssuer)")]
    UnknownIssuer,
    #[error(
        "is not signed by the swarm CA of tls.ca (its issuer bears the CA's name but another \
         key): every peer would refuse it (BadSignature)"
    )]
    ForeignSigner,
    #[error("has expired: every peer would refuse it (Expired)")]
    Expired,
    #[error("is not valid yet: every peer would refuse it (NotValidYet)")]
    NotValidYet,
    #[error("a peer would refuse it: {0}")]
    Refused(String),
    #[error("does not belong to the certificate of tls.cert: {0}")]
    KeyMismatch(String),
}

fn refused(e: rustls::Error) -> ChainError {
    match e {
        rustls::Error::InvalidCertificate(CertificateError::UnknownIssuer) => {
            ChainError::UnknownIssuer
        }
        rustls::Error::InvalidCertificate(CertificateError::BadSignature) => {
            ChainError::ForeignSigner
        }
        rustls::Error::InvalidCertificate(
            CertificateError::Expired | CertificateError::ExpiredContext { .. },
        ) => ChainError::Expired,
        rustls::Error::InvalidCertificate(
            CertificateError::NotValidYet | CertificateError::NotValidYetContext { .. },
        ) => ChainError::NotValidYet,
        other => ChainError::Refused(other.to_string()),
    }
}

/// rustls' ring provider, the one zenoh's TLS link installs (deprecated in rustls 0.23 only
/// for lacking post-quantum key exchange, which certificate checks do not use).
#[allow(deprecated)]
fn provider() -> rustls::crypto::CryptoProvider {
    rustls::crypto::ring::default_provider()
}

/// Checks the certificate `cert_pem` of `member` against the CA `ca_pem` as both kinds of
/// peer do (see the module docs), at `now`.
pub fn verify_chain(
    ca_pem: &[u8],
    cert_pem: &[u8],
    member: u16,
    now: UnixTime,
) -> Result<(), ChainError> {
    let ca =
        CertificateDer::from_pem_slice(ca_pem).map_err(|e| ChainError::Anchor(e.to_string()))?;
    let cert =
        CertificateDer::from_pem_slice(cert_pem).map_err(|e| ChainError::CertPem(e.to_string()))?;
    let mut roots = RootCertStore::empty();
    roots
        .add(ca)
        .map_err(|e| ChainError::Anchor(e.to_string()))?;
    let roots = Arc::new(roots);
    let provider = Arc::new(provider());
    let as_client = WebPkiClientVerifier::builder_with_provider(roots.clone(), provider.clone())
        .build()
        .map_err(|e| ChainError::Anchor(e.to_string()))?;
    as_client
        .verify_client_cert(&cert, &[], now)
        .map_err(refused)?;
    let as_server = WebPkiServerVerifier::builder_with_provider(roots, provider)
        .build()
        .map_err(|e| ChainError::Anchor(e.to_string()))?;
    let name = ServerName::try_from(common_name(member))
        .map_err(|e| ChainError::Refused(e.to_string()))?;
    as_server
        .verify_server_cert(&cert, &[], &name, &[], now)
        .map_err(refused)?;
    Ok(())
}

/// Checks that `key_pem` is the private key of the certificate `cert_pem`.
pub fn verify_key_matches(cert_pem: &[u8], key_pem: &[u8]) -> Result<(), ChainError> {
    let cert =
        CertificateDer::from_pem_slice(cert_pem).map_err(|e| ChainError::CertPem(e.to_string()))?;
    let key =
        PrivateKeyDer::from_pem_slice(key_pem).map_err(|e| ChainError::KeyPem(e.to_string()))?;
    let provider = provider();
    let signer = provider
        .key_provider
        .load_private_key(key)
        .map_err(|e| ChainError::KeyPem(e.to_string()))?;
    CertifiedKey::new(vec![cert], signer)
        .keys_match()
        .map_err(|e| ChainError::KeyMismatch(e.to_string()))
}
