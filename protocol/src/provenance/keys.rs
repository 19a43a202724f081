//! Each rover's own Ed25519 signing key and the swarm's table of members' public keys.
//!
//! * A member's key file (`member-<id>.sign`) holds the 32-byte Ed25519 seed as 64 hex
//!   digits, written owner-only and refused when the group or others may read it
//!   ([`crate::transport::secret_file`]), like the TLS key next to it.
//! * The public keys file (`signers.toml`) lists every member's public key, one line each:
//!   `0 = "<64 hex digits>"`. It is public: every rover gets the same file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ring::rand::{SecureRandom, SystemRandom};
use ring::signature::{ED25519, Ed25519KeyPair, KeyPair, UnparsedPublicKey};

use crate::key_hex;
use crate::setting_file::{self, SettingFileError};
use crate::transport::secret_file::{SecretFileError, check_private, write_private};

/// Bytes of an Ed25519 seed, a public key and a signature.
pub const SEED_BYTES: usize = 32;
pub const PUBLIC_BYTES: usize = 32;
pub const SIGNATURE_BYTES: usize = 64;

/// One Ed25519 signature.
pub type Signature = [u8; SIGNATURE_BYTES];

/// Why a signing key or the public keys could not be read or made.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum KeyFileError {
    /// The key file or the public keys file cannot be read, or is not keys.
    #[error(transparent)]
    File(#[from] SettingFileError),
    #[error("{0}")]
    Readable(String),
    #[error("writing {path}: {detail}")]
    Write { path: String, detail: String },
    #[error("no randomness for a new key: {0}")]
    Random(String),
}

/// The key file of member `member`, next to its certificate.
pub fn member_sign_file(member: u16) -> String {
    format!("member-{member}.sign")
}

/// The public keys file every rover gets.
pub const PUBLIC_KEYS_FILE: &str = "signers.toml";

/// A member's private signing key. `Debug` shows its public key only.
pub struct SigningKey {
    pair: Ed25519KeyPair,
}

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SigningKey(public {})", key_hex::encode(&self.public()))
    }
}

impl SigningKey {
    /// The key of this 32-byte seed (deterministic: tests use fixed seeds).
    pub fn from_seed(seed: &[u8; SEED_BYTES]) -> SigningKey {
        match Ed25519KeyPair::from_seed_unchecked(seed) {
            Ok(pair) => SigningKey { pair },
            // ring refuses only seeds of another length.
            Err(_) => unreachable!("a 32-byte Ed25519 seed is always accepted"),
        }
    }

    /// A fresh key from the system's randomness; returns the seed to store with it.
    pub fn generate() -> Result<(SigningKey, [u8; SEED_BYTES]), KeyFileError> {
        let mut seed = [0u8; SEED_BYTES];
        SystemRandom::new()
            .fill(&mut seed)
            .map_err(|e| KeyFileError::Random(e.to_string()))?;
        Ok((SigningKey::from_seed(&seed), seed))
    }

    /// Reads a key file (64 hex digits); refused when others may read it.
    pub fn from_file(field: &'static str, path: &Path) -> Result<SigningKey, KeyFileError> {
        match check_private(path) {
            Err(e @ SecretFileError::Readable { .. }) => {
                return Err(KeyFileError::Readable(format!("{field} = {e}")));
            }
            Err(SecretFileError::Io { .. }) | Ok(()) => {}
        }
        let text = setting_file::read_to_string(field, path)?;
        let seed = key_hex::decode::<SEED_BYTES>(&text).map_err(|e| {
            SettingFileError::invalid(field, path, format!("not an Ed25519 signing key: {e}"))
        })?;
        Ok(SigningKey::from_seed(&seed))
    }

    pub fn public(&self) -> [u8; PUBLIC_BYTES] {
        let mut out = [0u8; PUBLIC_BYTES];
        out.copy_from_slice(self.pair.public_key().as_ref());
        out
    }

    pub fn sign(&self, message: &[u8]) -> Signature {
        let mut out = [0u8; SIGNATURE_BYTES];
        out.copy_from_slice(self.pair.sign(message).as_ref());
        out
    }
}

/// Whether `signature` is `public`'s over `message`.
pub fn verify(public: &[u8; PUBLIC_BYTES], message: &[u8], signature: &[u8]) -> bool {
    UnparsedPublicKey::new(&ED25519, public)
        .verify(message, signature)
        .is_ok()
}

/// Every member's public key, by member id.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PublicKeys(BTreeMap<u16, [u8; PUBLIC_BYTES]>);

impl PublicKeys {
    pub fn insert(&mut self, member: u16, public: [u8; PUBLIC_BYTES]) {
        self.0.insert(member, public);
    }

    pub fn get(&self, member: u16) -> Option<&[u8; PUBLIC_BYTES]> {
        self.0.get(&member)
    }

    pub fn members(&self) -> impl Iterator<Item = u16> + '_ {
        self.0.keys().copied()
    }

    /// The file's text: one `id = "hex"` line per member, ascending.
    pub fn to_toml(&self) -> String {
        let mut out = String::from(
            "# Every swarm member's Ed25519 public key (provenance of relayed data; docs/rovers.md)\n",
        );
        for (m, k) in &self.0 {
            out.push_str(&format!("{m} = \"{}\"\n", key_hex::encode(k)));
        }
        out
    }

    /// Parses [`PublicKeys::to_toml`]'s format; `field` and `path` name the file in errors.
    pub fn parse(field: &'static str, path: &Path, text: &str) -> Result<PublicKeys, KeyFileError> {
        let invalid = |detail: String| SettingFileError::invalid(field, path, detail);
        let table: BTreeMap<String, String> =
            toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        let mut keys = PublicKeys::default();
        for (m, hex) in table {
            let member: u16 = m
                .parse()
                .map_err(|_| invalid(format!("`{m}` is not a member id")))?;
            let public = key_hex::decode::<PUBLIC_BYTES>(&hex)
                .map_err(|d| invalid(format!("member {member}: {d}")))?;
            keys.insert(member, public);
        }
        if keys.0.is_empty() {
            return Err(invalid("no member's public key".into()).into());
        }
        Ok(keys)
    }

    pub fn from_file(field: &'static str, path: &Path) -> Result<PublicKeys, KeyFileError> {
        let text = setting_file::read_to_string(field, path)?;
        PublicKeys::parse(field, path, &text)
    }
}

/// Writes a fresh signing key for `member` into `dir` (owner-only); returns its path and
/// public key.
pub fn write_member_key(
    dir: &Path,
    member: u16,
) -> Result<(PathBuf, [u8; PUBLIC_BYTES]), KeyFileError> {
    let (key, seed) = SigningKey::generate()?;
    let path = dir.join(member_sign_file(member));
    write_private(&path, format!("{}\n", key_hex::encode(&seed)).as_bytes()).map_err(|e| {
        KeyFileError::Write {
            path: path.display().to_string(),
            detail: e.to_string(),
        }
    })?;
    Ok((path, key.public()))
}

/// The public keys of every `member-<id>.sign` in `dir`, written to `dir/signers.toml`.
pub fn write_public_keys(dir: &Path) -> Result<(PathBuf, PublicKeys), KeyFileError> {
    let read_err = |e: std::io::Error| SettingFileError::read("--dir", dir, e);
    let mut keys = PublicKeys::default();
    for entry in std::fs::read_dir(dir).map_err(read_err)? {
        let path = entry.map_err(read_err)?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let Some(id) = name
            .strip_prefix("member-")
            .and_then(|r| r.strip_suffix(".sign"))
            .and_then(|id| id.parse::<u16>().ok())
        else {
            continue;
        };
        keys.insert(id, SigningKey::from_file("signing key", &path)?.public());
    }
    if keys.0.is_empty() {
        return Err(SettingFileError::invalid("--dir", dir, "no member-<id>.sign in it").into());
    }
    let path = dir.join(PUBLIC_KEYS_FILE);
    std::fs::write(&path, keys.to_toml()).map_err(|e| KeyFileError::Write {
        path: path.display().to_string(),
        detail: e.to_string(),
    })?;
    Ok((path, keys))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signatures_verify_only_for_their_key_and_message() {
        let a = SigningKey::from_seed(&[1; 32]);
        let b = SigningKey::from_seed(&[2; 32]);
        let sig = a.sign(b"entry");
        assert!(verify(&a.public(), b"entry", &sig));
        assert!(!verify(&b.public(), b"entry", &sig));
        assert!(!verify(&a.public(), b"entrz", &sig));
        assert!(!verify(&a.public(), b"entry", &sig[..63]));
        // Deterministic: the same key signs the same message the same way.
        assert_eq!(sig, SigningKey::from_seed(&[1; 32]).sign(b"entry"));
        assert!(!format!("{a:?}").contains(&key_hex::encode(&[1; 32])));
    }

    #[test]
    fn key_files_round_trip_and_private_ones_stay_private() {
        let dir = tempfile::tempdir().unwrap();
        let (path, p0) = write_member_key(dir.path(), 0).unwrap();
        let (_, p3) = write_member_key(dir.path(), 3).unwrap();
        assert_eq!(
            SigningKey::from_file("signing.key", &path)
                .unwrap()
                .public(),
            p0
        );
        let (file, keys) = write_public_keys(dir.path()).unwrap();
        assert_eq!(keys.get(0), Some(&p0));
        assert_eq!(keys.get(3), Some(&p3));
        assert_eq!(keys.members().collect::<Vec<_>>(), vec![0, 3]);
        assert_eq!(
            PublicKeys::from_file("signing.public_keys", &file).unwrap(),
            keys
        );
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        match SigningKey::from_file("signing.key", &path) {
            Err(KeyFileError::Readable(why)) => {
                assert!(
                    why.contains("signing.key") && why.contains("chmod 600"),
                    "{why}"
                )
            }
            other => panic!("{other:?}"),
        }
        let bad = dir.path().join("bad.toml");
        for text in ["0 = \"abc\"\n", "x = \"00\"\n", "", "0 = 3\n"] {
            assert!(
                matches!(
                    PublicKeys::parse("signing.public_keys", &bad, text),
                    Err(KeyFileError::File(SettingFileError::Invalid { .. }))
                ),
                "{text:?} accepted"
            );
        }
    }
}
