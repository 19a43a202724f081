//! Making a swarm's certificates with rcgen: one CA per swarm, one certificate and key per
//! member (CN [`common_name`]), written as PEM files that [`ZenohTls`] names. Used by
//! `swarmrank-certs` (and `scripts/make-swarm-certs.sh`) for real rovers and by the tests,
//! which make theirs at run time in a temporary folder ([`tls_pair`]) instead of committing
//! private keys.
//!
//! Keys are ECDSA P-384 with SHA-384 ([`KEY_ALGORITHM`], named here rather than left to
//! rcgen's default; rustls and zenoh take the PKCS#8 PEM). A member certificate has both TLS
//! usages (client and server auth): a rover listens and connects. Its subject alternative
//! names are `member-<id>` and the hosts (IP addresses or DNS names) its peers connect to:
//! a connecting rover checks the name (see [`super::tls`]). Private keys are written 0600
//! every time ([`crate::transport::secret_file::write_private`]). There is no revocation
//! list: zenoh's TLS link reads none (see [`super::tls`]), so validity is kept short
//! ([`Validity`]) and a compromised swarm gets a new CA.

use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose, PKCS_ECDSA_P384_SHA384, SignatureAlgorithm,
};
use time::{Duration, OffsetDateTime};

use super::tls::{ZenohTls, common_name};

/// The key type of the CA and of every member: ECDSA on P-384, signed with SHA-384.
pub const KEY_ALGORITHM: &SignatureAlgorithm = &PKCS_ECDSA_P384_SHA384;

/// The hosts a test swarm on one machine connects to (`tls/127.0.0.1:port`).
pub const LOOPBACK_HOSTS: [&str; 2] = ["127.0.0.1", "localhost"];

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
        let key = KeyPair::generate_for(KEY_ALGORITHM)?;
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

    /// A certificate and key for `member`, valid for the name `member-<id>` and `hosts`
    /// (IP addresses or DNS names): (certificate PEM, key PEM).
    pub fn issue(
        &self,
        member: u16,
        validity: Validity,
        hosts: &[String],
    ) -> Result<(String, String), CertError> {
        let key = KeyPair::generate_for(KEY_ALGORITHM)?;
        let mut names = vec![common_name(member)];
        names.extend(hosts.iter().cloned());
        let mut p = CertificateParams::new(names)?;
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
        hosts: &[String],
    ) -> Result<(PathBuf, PathBuf), CertError> {
        let (cert, key) = self.issue(member, validity, hosts)?;
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let cert_path = dir.join(member_cert_file(member));
        let key_path = dir.join(member_key_file(member));
        write_file(&cert_path, &cert, false)?;
        write_file(&key_path, &key, true)?;
        Ok((cert_path, key_path))
    }
}

/// A certificate 0644, a key 0600 (also over an existing file with a wider mode).
fn write_file(path: &Path, text: &str, secret: bool) -> Result<(), CertError> {
    if secret {
        return crate::transport::secret_file::write_private(path, text.as_bytes())
            .map_err(io_err(path));
    }
    std::fs::write(path, text).map_err(io_err(path))
}

/// Member `member`'s TLS files in `dir`, issued by `ca` (whose `ca.pem` is written there
/// too) for the [`LOOPBACK_HOSTS`], for a swarm of `members`: what a test hands to
/// [`super::ZenohConfig::tls`].
pub fn tls_pair(
    dir: &Path,
    ca: &SwarmCa,
    member: u16,
    members: &[u16],
    validity: Validity,
) -> Result<ZenohTls, CertError> {
    let hosts: Vec<String> = LOOPBACK_HOSTS.iter().map(|h| h.to_string()).collect();
    tls_pair_for(dir, ca, member, members, validity, &hosts)
}

/// [`tls_pair`] for a member its peers dial at `hosts`.
pub fn tls_pair_for(
    dir: &Path,
    ca: &SwarmCa,
    member: u16,
    members: &[u16],
    validity: Validity,
    hosts: &[String],
) -> Result<ZenohTls, CertError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let ca_path = dir.join(CA_CERT);
    write_file(&ca_path, &ca.cert_pem, false)?;
    let (cert, key) = ca.write_member(dir, member, validity, hosts)?;
    Ok(ZenohTls {
        ca: ca_path,
        cert,
        key,
        members: members.to_vec(),
        verify_name: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setting_file::SettingFileError;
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
            Err(TlsError::File(SettingFileError::Invalid {
                field,
                path,
                detail,
            })) => {
                assert_eq!((field, path.as_str()), ("tls.cert", cert.as_str()));
                assert!(detail.contains("`member-2`"), "{detail}");
            }
            other => panic!("{other:?}"),
        }
        let expired = tls_pair(&dir, &ca, 1, &[0, 1], Validity::Expired).unwrap();
        assert!(matches!(expired.check(1),
            Err(TlsError::File(SettingFileError::Invalid { field: "tls.cert", detail, .. })) if detail.starts_with("expired on")));
        let mut missing = tls.clone();
        missing.key = dir.join("nope.key");
        assert!(matches!(
            missing.check(3),
            Err(TlsError::File(SettingFileError::Read {
                field: "tls.key",
                ..
            }))
        ));
        let mut not_ca = tls.clone();
        not_ca.ca = tls.cert.clone();
        assert!(matches!(
            not_ca.check(3),
            Err(TlsError::File(SettingFileError::Invalid {
                field: "tls.ca",
                ..
            }))
        ));
        assert!(matches!(tls.check(7), Err(TlsError::Members(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn refusal(tls: &ZenohTls, member: u16) -> (&'static str, String) {
        match tls.check(member) {
            Err(TlsError::File(SettingFileError::Invalid { field, detail, .. })) => (field, detail),
            other => panic!("{other:?}"),
        }
    }

    /// What the peers would refuse is refused at load, with the reason: a certificate of
    /// another CA, a key that is not the certificate's, a key file others may read; a
    /// re-issued key is 0600 even over a 0644 file; the keys are P-384.
    #[test]
    fn foreign_mismatched_and_readable_are_refused_at_load() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let ca = SwarmCa::generate("swarm", 1).unwrap();
        let other = SwarmCa::generate("another swarm", 1).unwrap();
        let good = tls_pair(&dir.path().join("good"), &ca, 1, &[0, 1], Validity::Days(1)).unwrap();
        good.check(1).unwrap();
        let mut foreign = tls_pair(
            &dir.path().join("foreign"),
            &other,
            1,
            &[0, 1],
            Validity::Days(1),
        )
        .unwrap();
        foreign.ca = good.ca.clone();
        let (field, why) = refusal(&foreign, 1);
        assert_eq!(field, "tls.cert");
        assert!(
            why.contains("not signed by the swarm CA") && why.contains("UnknownIssuer"),
            "{why}"
        );
        let mut mismatched = good.clone();
        mismatched.key = foreign.key.clone();
        let (field, why) = refusal(&mismatched, 1);
        assert_eq!(field, "tls.key");
        assert!(why.contains("does not belong to the certificate"), "{why}");
        std::fs::set_permissions(&good.key, std::fs::Permissions::from_mode(0o644)).unwrap();
        let (field, why) = refusal(&good, 1);
        assert_eq!(field, "tls.key");
        assert!(
            why.contains("mode 0644") && why.contains("chmod 600"),
            "{why}"
        );
        // Re-issuing over the 0644 key makes it 0600 again.
        let again = tls_pair(&dir.path().join("good"), &ca, 1, &[0, 1], Validity::Days(1)).unwrap();
        let mode = std::fs::metadata(&again.key).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        again.check(1).unwrap();
        let pem = std::fs::read_to_string(&again.cert).unwrap();
        let (_, block) = x509_parser::pem::parse_x509_pem(pem.as_bytes()).unwrap();
        let cert = block.parse_x509().unwrap();
        let spki = cert.public_key();
        let curve = spki
            .algorithm
            .parameters
            .as_ref()
            .and_then(|p| p.as_oid().ok());
        assert_eq!(
            curve.map(|o| o.to_id_string()).as_deref(),
            Some("1.3.132.0.34"),
            "P-384"
        );
    }

    /// The workspace's patch leaves zenoh's TLS client no public web roots (the swarm CA is
    /// its only trust anchor).
    #[test]
    fn no_public_web_roots_are_compiled_in() {
        assert!(webpki_roots::TLS_SERVER_ROOTS.is_empty());
    }
}
