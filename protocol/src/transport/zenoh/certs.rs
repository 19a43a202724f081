//! Making a swarm's certificates with rcgen: one CA per swarm, one certificate and key per
//! member (CN [`common_name`]), written as PEM files that [`ZenohTls`] names. Used by
//! `swarmrank-certs` (and `scripts/make-swarm-certs.sh`) for real rovers and by the tests,
//! which make theirs at run time in a temporary folder ([`tls_pair`]) instead of committing
//! private keys.
//!
//! Keys are ECDSA P-256 (rcgen's default; rustls and zenoh take PKCS#8). A member
//! certificate has both TLS usages (client and server auth): a rover listens and connects.
//! There is no revocation list: zenoh's TLS link reads none (see [`super::tls`]), so
//! validity is kept short ([`Validity`]) and a compromised swarm gets a new CA.

use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use time::{Duration, OffsetDateTime};

use super::tls::{ZenohTls, common_name};

/// File names inside a certificate folder.
pub const CA_CERT: &str = "ca.pem";
pub const CA_KEY: &str = "ca.key";

pub fn member_cert_file(member: u16) -> String {
    format!("{}.pem", common_name(member))
}

pub fn member_key_file(member: u16) -> String {
    format!("{}.key", common_name(member))
}

#[derive(Debug, thiserror::Error)]
pub enum CertError {
    #[error("making a certificate: {0}")]
    Rcgen(#[from] rcgen::Error),
    #[error("{path}: {detail}")]
    Io { path: String, detail: String },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CertError + '_ {
    move |e| CertError::Io {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

/// When a certificate is valid, relative to now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Validity {
    /// From an hour ago (clock skew between rovers) for this many days.
    Days(u32),
    /// Expired an hour ago (valid for the day before): for the refusal tests.
    Expired,
}

impl Validity {
    fn apply(self, p: &mut CertificateParams) {
        let now = OffsetDateTime::now_utc();
        let (from, until) = match self {
            Validity::Days(d) => (now - Duration::hours(1), now + Duration::days(d.into())),
            Validity::Expired => (now - Duration::days(1), now - Duration::hours(1)),
        };
        p.not_before = from;
        p.not_after = until;
    }
}

/// A swarm CA: its certificate (PEM) and its signing key.
pub struct SwarmCa {
    pub cert_pem: String,
    issuer: Issuer<'static, KeyPair>,
}

impl SwarmCa {
    /// A new CA named `name` (its CN), valid for `days`.
    pub fn generate(name: &str, days: u32) -> Result<SwarmCa, CertError> {
        let key = KeyPair::generate()?;
        let mut p = CertificateParams::new(Vec::<String>::new())?;
        p.distinguished_name.push(DnType::CommonName, name);
        p.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        Validity::Days(days).apply(&mut p);
        let cert = p.self_signed(&key)?;
        Ok(SwarmCa {
            cert_pem: cert.pem(),
            issuer: Issuer::new(p, key),
        })
    }

    /// The CA of folder `dir` (`ca.pem`, `ca.key`), to issue more member certificates.
    pub fn load(dir: &Path) -> Result<SwarmCa, CertError> {
        let cert_path = dir.join(CA_CERT);
        let key_path = dir.join(CA_KEY);
        let cert_pem = std::fs::read_to_string(&cert_path).map_err(io_err(&cert_path))?;
        let key_pem = std::fs::read_to_string(&key_path).map_err(io_err(&key_path))?;
        let key = KeyPair::from_pem(&key_pem)?;
        let issuer = Issuer::from_ca_cert_pem(&cert_pem, key)?;
        Ok(SwarmCa { cert_pem, issuer })
    }

    /// Writes `ca.pem` and `ca.key` (mode 0600) into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), CertError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        write_file(&dir.join(CA_CERT), &self.cert_pem, false)?;
        write_file(&dir.join(CA_KEY), &self.issuer.key().serialize_pem(), true)
    }

    /// A certificate and key for `member`: (certificate PEM, key PEM).
    pub fn issue(&self, member: u16, validity: Validity) -> Result<(String, String), CertError> {
        let key = KeyPair::generate()?;
        let mut p = CertificateParams::new(Vec::<String>::new())?;
        p.distinguished_name
            .push(DnType::CommonName, common_name(member));
        p.is_ca = IsCa::ExplicitNoCa;
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        p.use_authority_key_identifier_extension = true;
        validity.apply(&mut p);
        let cert = p.signed_by(&key, &self.issuer)?;
        Ok((cert.pem(), key.serialize_pem()))
    }

    /// Writes `member-<m>.pem` and `member-<m>.key` (mode 0600) into `dir`; returns their
    /// paths.
    pub fn write_member(
        &self,
        dir: &Path,
        member: u16,
        validity: Validity,
    ) -> Result<(PathBuf, PathBuf), CertError> {
        let (cert, key) = self.issue(member, validity)?;
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let cert_path = dir.join(member_cert_file(member));
        let key_path = dir.join(member_key_file(member));
        write_file(&cert_path, &cert, false)?;
        write_file(&key_path, &key, true)?;
        Ok((cert_path, key_path))
    }
}

fn write_file(path: &Path, text: &str, secret: bool) -> Result<(), CertError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(if secret { 0o600 } else { 0o644 })
        .open(path)
        .map_err(io_err(path))?;
    f.write_all(text.as_bytes()).map_err(io_err(path))
}

/// Member `member`'s TLS files in `dir`, issued by `ca` (whose `ca.pem` is written there
/// too), for a swarm of `members`: what a test hands to [`super::ZenohConfig::tls`].
pub fn tls_pair(
    dir: &Path,
    ca: &SwarmCa,
    member: u16,
    members: &[u16],
    validity: Validity,
) -> Result<ZenohTls, CertError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let ca_path = dir.join(CA_CERT);
    write_file(&ca_path, &ca.cert_pem, false)?;
    let (cert, key) = ca.write_member(dir, member, validity)?;
    Ok(ZenohTls {
        ca: ca_path,
        cert,
        key,
        members: members.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::zenoh::tls::TlsError;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("swarmrank-certs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A CA written and loaded again issues certificates that pass the load checks; the
    /// checks name the field and file of a wrong CN, an expired certificate and a missing
    /// file.
    #[test]
    fn issued_files_pass_the_checks_and_bad_ones_are_named() {
        let dir = temp("checks");
        let ca = SwarmCa::generate("swarmrank test CA", 2).unwrap();
        ca.write(&dir).unwrap();
        let ca = SwarmCa::load(&dir).unwrap();
        let tls = tls_pair(&dir, &ca, 3, &[0, 1, 2, 3], Validity::Days(1)).unwrap();
        tls.check(3).unwrap();
        let cert = tls.cert.display().to_string();
        match tls.check(2) {
            Err(TlsError::Invalid {
                field,
                path,
                detail,
            }) => {
                assert_eq!((field, path.as_str()), ("tls.cert", cert.as_str()));
                assert!(detail.contains("`member-2`"), "{detail}");
            }
            other => panic!("{other:?}"),
        }
        let expired = tls_pair(&dir, &ca, 1, &[0, 1], Validity::Expired).unwrap();
        assert!(matches!(expired.check(1),
            Err(TlsError::Invalid { field: "tls.cert", detail, .. }) if detail.starts_with("expired on")));
        let mut missing = tls.clone();
        missing.key = dir.join("nope.key");
        assert!(matches!(
            missing.check(3),
            Err(TlsError::Read {
                field: "tls.key",
                ..
            })
        ));
        let mut not_ca = tls.clone();
        not_ca.ca = tls.cert.clone();
        assert!(matches!(
            not_ca.check(3),
            Err(TlsError::Invalid {
                field: "tls.ca",
                ..
            })
        ));
        assert!(matches!(tls.check(7), Err(TlsError::Members(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
