//! zenoh's own TLS transport with per-member identity: which files a member presents and
//! trusts, their checks at load, and their translation into zenoh's `transport/link/tls`
//! keys (plus the swarm's access control, [`super::acl`]).
//!
//! * **Mutual authentication.** Every member has one certificate and key, signed by the
//!   swarm's CA ([`super::certs`]); it presents them both when it listens and when it
//!   connects (`listen_certificate` = `connect_certificate`), and `enable_mtls` makes the
//!   listener demand a certificate from the swarm CA of every connecting member. TLS 1.3
//!   only (zenoh's choice under mTLS).
//! * **Only the swarm CA is trusted**, as listener and as client: the listener's only root
//!   is `root_ca_certificate`; zenoh's client would add Mozilla's public web roots, which the
//!   workspace patches out (`patches/webpki-roots`).
//! * **Identity is the common name.** A member's certificate carries CN `member-<id>`
//!   ([`common_name`]); the access control keys its rules on it.
//! * **Server names are checked** (`verify_name_on_connect`, [`ZenohTls::verify_name`]): a
//!   connecting rover accepts only a certificate naming the host it dialled (an IP address
//!   or DNS name among its subject alternative names, given when it is issued), so a
//!   member cannot answer in another's place. Rovers on DHCP without reserved addresses
//!   can turn it off (`tls.verify_name = false`, with a warning at start): the CA and the
//!   access control still hold.
//! * **Expiry.** rustls refuses an expired certificate at the handshake, and
//!   `close_link_on_expiration` closes a live link when its peer's certificate expires, so
//!   short-lived certificates take effect without a restart.
//! * **No revocation.** zenoh 1.10's TLS link loads no CRL and asks no OCSP responder, so a
//!   certificate cannot be revoked: the operational answer is certificates that expire soon
//!   (days, reissued before each trial) and, for a lost or compromised rover, a new CA for
//!   the swarm (every rover gets a new certificate; the old CA's ones stop working).
//! * **Checked at load.** [`ZenohTls::check`] reads every file and refuses, naming the
//!   field, the file and the reason, one that is missing, holds no PEM block of the right
//!   kind, a certificate whose CN is not this member's, one its peers would refuse (not
//!   signed by the swarm CA, expired: [`super::verify`] runs rustls' own verifiers), a key
//!   that is not the certificate's, or a key file the group or others may read: a rover
//!   would otherwise start and never connect, with zenoh retrying in the background.

use std::path::{Path, PathBuf};

use rustls::pki_types::UnixTime;
use serde::Deserialize;

use super::verify::{verify_chain, verify_key_matches};
use crate::setting_file::{SettingFileError, read_to_string};
use crate::transport::secret_file::{SecretFileError, check_private};

/// The certificate common name of member `member`.
pub fn common_name(member: u16) -> String {
    format!("member-{member}")
}

/// What a TLS member presents and trusts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohTls {
    /// The swarm CA's certificate (PEM): the only issuer a connecting member may have.
    pub ca: PathBuf,
    /// This member's certificate (PEM), CN [`common_name`] of its id.
    pub cert: PathBuf,
    /// This member's private key (PEM, PKCS#8, RSA or SEC1).
    pub key: PathBuf,
    /// Every member id of the swarm: the access control names each one's key expressions.
    pub members: Vec<u16>,
    /// Check the server's name when connecting (see the module docs).
    pub verify_name: bool,
}

/// `[tls]` of a zenoh settings file: paths, and optionally the swarm's member ids (the
/// agent binary fills in `0..team size` when they are left out).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSettings {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
    #[serde(default)]
    pub members: Vec<u16>,
    /// `false` turns the server-name check off (warned at start; see the module docs).
    #[serde(default = "yes")]
    pub verify_name: bool,
}

fn yes() -> bool {
    true
}

impl TlsSettings {
    pub fn to_tls(&self) -> ZenohTls {
        ZenohTls {
            ca: self.ca.clone(),
            cert: self.cert.clone(),
            key: self.key.clone(),
            members: self.members.clone(),
            verify_name: self.verify_name,
        }
    }
}

/// Why a TLS setting was refused; `field` is the settings key (`tls.ca`, …).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum TlsError {
    /// A certificate or key file cannot be read or is refused.
    #[error(transparent)]
    File(#[from] SettingFileError),
    #[error("tls.members: {0}")]
    Members(String),
}

impl ZenohTls {
    /// Checks every file and the member list for member `member` (see the module docs).
    pub fn check(&self, member: u16) -> Result<(), TlsError> {
        if self.members.is_empty() {
            return Err(TlsError::Members(
                "empty: the access control needs every member id of the swarm".into(),
            ));
        }
        if !self.members.contains(&member) {
            return Err(TlsError::Members(format!(
                "{:?} does not list this endpoint's member {member}",
                self.members
            )));
        }
        let ca = read_to_string("tls.ca", &self.ca)?;
        let ca_facts = cert_facts("tls.ca", &self.ca, &ca)?;
        if !ca_facts.is_ca {
            return Err(invalid("tls.ca", &self.ca, "is not a CA certificate"));
        }
        if ca_facts.expired {
            return Err(invalid(
                "tls.ca",
                &self.ca,
                &format!("the CA expired on {}", ca_facts.not_after),
            ));
        }
        let cert = read_to_string("tls.cert", &self.cert)?;
        let facts = cert_facts("tls.cert", &self.cert, &cert)?;
        let want = common_name(member);
        if facts.common_name.as_deref() != Some(want.as_str()) {
            return Err(invalid(
                "tls.cert",
                &self.cert,
                &format!(
                    "its common name is {:?}, but member {member} must present `{want}`",
                    facts.common_name
                ),
            ));
        }
        if facts.expired {
            return Err(invalid(
                "tls.cert",
                &self.cert,
                &format!("expired on {}", facts.not_after),
            ));
        }
        verify_chain(ca.as_bytes(), cert.as_bytes(), member, UnixTime::now())
            .map_err(|e| invalid("tls.cert", &self.cert, &e.to_string()))?;
        check_private(&self.key).map_err(|e| match e {
            SecretFileError::Io { detail, .. } => {
                SettingFileError::read("tls.key", &self.key, detail).into()
            }
            readable => invalid("tls.key", &self.key, &readable.to_string()),
        })?;
        let key = read_to_string("tls.key", &self.key)?;
        if !key.contains("PRIVATE KEY-----") {
            return Err(invalid("tls.key", &self.key, "holds no PEM private key"));
        }
        verify_key_matches(cert.as_bytes(), key.as_bytes())
            .map_err(|e| invalid("tls.key", &self.key, &e.to_string()))?;
        Ok(())
    }

    /// zenoh's `transport/link/tls` keys for these files (values as JSON).
    pub fn zenoh_settings(&self) -> Vec<(&'static str, String)> {
        let path = |p: &Path| json_string(&p.to_string_lossy());
        vec![
            ("transport/link/tls/root_ca_certificate", path(&self.ca)),
            ("transport/link/tls/listen_certificate", path(&self.cert)),
            ("transport/link/tls/listen_private_key", path(&self.key)),
            ("transport/link/tls/connect_certificate", path(&self.cert)),
            ("transport/link/tls/connect_private_key", path(&self.key)),
            ("transport/link/tls/enable_mtls", "true".into()),
            (
                "transport/link/tls/verify_name_on_connect",
                self.verify_name.to_string(),
            ),
            ("transport/link/tls/close_link_on_expiration", "true".into()),
        ]
    }
}

fn invalid(field: &'static str, path: &Path, detail: &str) -> TlsError {
    SettingFileError::invalid(field, path, detail).into()
}

/// What the checks need from a PEM certificate.
struct CertFacts {
    common_name: Option<String>,
    is_ca: bool,
    expired: bool,
    not_after: String,
}

fn cert_facts(field: &'static str, path: &Path, pem: &str) -> Result<CertFacts, TlsError> {
    let bad = |detail: String| invalid(field, path, &detail);
    if !pem.contains("-----BEGIN CERTIFICATE-----") {
        return Err(bad("holds no PEM certificate".into()));
    }
    let (_, block) = x509_parser::pem::parse_x509_pem(pem.as_bytes())
        .map_err(|e| bad(format!("not a readable PEM block: {e}")))?;
    let cert = block
        .parse_x509()
        .map_err(|e| bad(format!("not a readable certificate: {e}")))?;
    let common_name = cert
        .subject()
        .iter_common_name()
        .next()
        .map(|cn| cn.as_str().map(str::to_string).unwrap_or_default());
    let validity = cert.validity();
    Ok(CertFacts {
        common_name,
        is_ca: cert.is_ca(),
        expired: validity.not_after < x509_parser::time::ASN1Time::now(),
        not_after: validity.not_after.to_string(),
    })
}

/// `s` as a JSON string literal (zenoh's config takes JSON5 values).
pub(super) fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
