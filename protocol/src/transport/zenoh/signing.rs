//! `[signing]` of a rover's peers file: whether this rover signs what it originates and
//! checks what others relay ([`crate::provenance`]), and which key files it uses.
//!
//! **On by default.** A peers file without `[signing]` signs, with the files
//! `swarmrank-certs member` writes next to the rover's certificate: `member-<id>.sign` (this
//! rover's Ed25519 key) and `signers.toml` (every member's public key) in the folder of
//! `tls.cert`. `key` and `public_keys` name other files; a plain-tcp file (`insecure = true`,
//! no certificate to sit next to) must name them. Turning it off takes an explicit
//! `enabled = false`, which [`SigningMode::warning`] warns about at start and the trial
//! records, as `insecure = true` is.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::config::{SettingsError, ZenohSettings};
use crate::provenance::{KeyFileError, PUBLIC_KEYS_FILE, PublicKeys, SigningKey, member_sign_file};
use crate::setting_file::SettingFileError;

/// `[signing]` as the file states it; every key optional (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningSettings {
    /// `false`: nothing is signed nor checked (warned at start, recorded in the trial).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// This member's Ed25519 key (owner-only); default `member-<id>.sign` next to `tls.cert`.
    #[serde(default)]
    pub key: Option<PathBuf>,
    /// Every member's public key; default `signers.toml` next to `tls.cert`.
    #[serde(default)]
    pub public_keys: Option<PathBuf>,
}

fn yes() -> bool {
    true
}

impl Default for SigningSettings {
    fn default() -> Self {
        SigningSettings {
            enabled: true,
            key: None,
            public_keys: None,
        }
    }
}

/// Whether a rover signs and checks (what `trial.toml` and the bridge's summary record).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SigningMode {
    On,
    /// `[signing] enabled = false`.
    Off,
}

impl SigningMode {
    pub fn as_str(self) -> &'static str {
        match self {
            SigningMode::On => "on",
            SigningMode::Off => "off",
        }
    }

    /// The warning to print at start, if this setting deserves one.
    pub fn warning(self) -> Option<&'static str> {
        match self {
            SigningMode::On => None,
            SigningMode::Off => Some(
                "signing.enabled = false: relayed entries, factors, beliefs, model records and \
                 presence are not signed by their robots; any swarm member can speak for \
                 another or keep a dead rover looking alive (see docs/rovers.md)",
            ),
        }
    }
}

/// Where a file of `[signing]` comes from (a defaulted one's error says so).
#[derive(Debug, Clone, PartialEq, Eq)]
struct SigningFile {
    path: PathBuf,
    defaulted: bool,
}

/// The key file and the public keys file, resolved (given or next to `tls.cert`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SigningFiles {
    key: SigningFile,
    public_keys: SigningFile,
}

impl SigningFiles {
    pub fn key(&self) -> &Path {
        &self.key.path
    }

    pub fn public_keys(&self) -> &Path {
        &self.public_keys.path
    }
}

impl ZenohSettings {
    /// [`SigningMode::On`] unless the file says `[signing] enabled = false`.
    pub fn signing_mode(&self) -> SigningMode {
        match &self.signing {
            Some(s) if !s.enabled => SigningMode::Off,
            _ => SigningMode::On,
        }
    }

    /// The files signing uses, `None` when it is off; refused when they cannot be found
    /// (no `tls.cert` to sit next to) or when `enabled = false` names files too.
    pub fn signing_files(&self) -> Result<Option<SigningFiles>, SettingsError> {
        let s = self.signing.clone().unwrap_or_default();
        if !s.enabled {
            if s.key.is_some() || s.public_keys.is_some() {
                return Err(SettingsError::SigningOffWithKeys);
            }
            return Ok(None);
        }
        let beside = self
            .tls
            .as_ref()
            .map(|t| t.cert.parent().unwrap_or(Path::new("")).to_path_buf());
        let resolve = |given: Option<PathBuf>, name: String| match (given, &beside) {
            (Some(path), _) => Some(SigningFile {
                path,
                defaulted: false,
            }),
            (None, Some(dir)) => Some(SigningFile {
                path: dir.join(name),
                defaulted: true,
            }),
            (None, None) => None,
        };
        let key = resolve(s.key, member_sign_file(self.member));
        let public_keys = resolve(s.public_keys, PUBLIC_KEYS_FILE.to_string());
        match (key, public_keys) {
            (Some(key), Some(public_keys)) => Ok(Some(SigningFiles { key, public_keys })),
            _ => Err(SettingsError::NoSigningFiles),
        }
    }

    /// This member's signing key and the swarm's public keys, read and checked: the key
    /// file owner-only and an Ed25519 key, the public keys file listing this member with
    /// this key's public half, and every `tls.members` id; `None` when signing is off.
    pub fn signing(&self) -> Result<Option<(SigningKey, PublicKeys)>, SettingsError> {
        let Some(files) = self.signing_files()? else {
            return Ok(None);
        };
        let key = read_defaulted(&files.key, "signing.key", SigningKey::from_file)?;
        let keys = read_defaulted(&files.public_keys, "signing.public_keys", |f, p| {
            PublicKeys::from_file(f, p)
        })?;
        let invalid = |detail: String| {
            KeyFileError::from(SettingFileError::invalid(
                "signing.public_keys",
                files.public_keys(),
                detail,
            ))
        };
        if keys.get(self.member) != Some(&key.public()) {
            return Err(invalid(format!(
                "member {}'s public key is not the one of signing.key = {} (rerun \
                 `swarmrank-certs signers` and hand out the new file)",
                self.member,
                files.key().display()
            ))
            .into());
        }
        let members = self
            .tls
            .as_ref()
            .map(|t| t.members.clone())
            .unwrap_or_default();
        if let Some(m) = members.iter().find(|&&m| keys.get(m).is_none()) {
            return Err(invalid(format!("no public key for member {m}")).into());
        }
        Ok(Some((key, keys)))
    }
}

/// Reads `file` with `read`; a defaulted file that is missing is refused saying where it
/// was looked for and how to name another or turn signing off.
fn read_defaulted<T>(
    file: &SigningFile,
    field: &'static str,
    read: impl FnOnce(&'static str, &Path) -> Result<T, KeyFileError>,
) -> Result<T, SettingsError> {
    if file.defaulted && !file.path.exists() {
        return Err(SettingsError::DefaultSigningFile {
            field,
            path: file.path.display().to_string(),
        });
    }
    Ok(read(field, &file.path)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::provenance::{write_member_key, write_public_keys};

    fn peers(dir: &Path, text: &str) -> ZenohSettings {
        let path = dir.join("peers.toml");
        std::fs::write(&path, text).unwrap();
        ZenohSettings::read_peers_file(&path, 1, 2).unwrap()
    }

    fn tls_text(dir: &Path) -> String {
        format!(
            "key_prefix = \"s\"\n[tls]\nca = \"{0}/ca.pem\"\ncert = \"{0}/member-1.pem\"\n\
             key = \"{0}/member-1.key\"\n",
            dir.display()
        )
    }

    /// Without `[signing]` a rover signs with the files next to its certificate; a missing
    /// one is refused naming where it was looked for and how to turn signing off.
    #[test]
    fn signing_is_on_by_default_with_the_files_next_to_the_certificate() {
        let dir = tempfile::tempdir().unwrap();
        let s = peers(dir.path(), &tls_text(dir.path()));
        assert_eq!(s.signing_mode(), SigningMode::On);
        let files = s.signing_files().unwrap().unwrap();
        assert_eq!(files.key(), dir.path().join("member-1.sign"));
        assert_eq!(files.public_keys(), dir.path().join("signers.toml"));
        match s.signing() {
            Err(e @ SettingsError::DefaultSigningFile { field, .. }) => {
                assert_eq!(field, "signing.key");
                let text = e.to_string();
                assert!(
                    text.contains("member-1.sign") && text.contains("enabled = false"),
                    "{text}"
                );
            }
            other => panic!("{other:?}"),
        }
        write_member_key(dir.path(), 0).unwrap();
        let (_, p1) = write_member_key(dir.path(), 1).unwrap();
        write_public_keys(dir.path()).unwrap();
        let (key, keys) = s.signing().unwrap().unwrap();
        assert_eq!((key.public(), keys.get(1)), (p1, Some(&p1)));
        // A key others may read is refused, naming the field and the file.
        use std::os::unix::fs::PermissionsExt;
        let k1 = dir.path().join("member-1.sign");
        std::fs::set_permissions(&k1, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = s.signing().unwrap_err().to_string();
        assert!(
            e.contains("signing.key") && e.contains("member-1.sign"),
            "{e}"
        );
        std::fs::set_permissions(&k1, std::fs::Permissions::from_mode(0o600)).unwrap();
        // Not a key at all.
        std::fs::write(&k1, "not hex\n").unwrap();
        let e = s.signing().unwrap_err().to_string();
        assert!(
            e.contains("signing.key") && e.contains("not an Ed25519"),
            "{e}"
        );
    }

    /// Off only when said; `enabled = false` naming files is refused (which was meant?);
    /// plain tcp must name its files (no certificate to sit next to).
    #[test]
    fn signing_off_only_when_said_and_insecure_files_name_their_keys() {
        let dir = tempfile::tempdir().unwrap();
        let off = peers(
            dir.path(),
            &format!("{}[signing]\nenabled = false\n", tls_text(dir.path())),
        );
        assert_eq!(off.signing_mode(), SigningMode::Off);
        assert!(off.signing().unwrap().is_none());
        assert!(
            SigningMode::Off
                .warning()
                .unwrap()
                .contains("enabled = false")
        );
        assert_eq!(SigningMode::On.warning(), None);
        let both = peers(
            dir.path(),
            &format!(
                "{}[signing]\nenabled = false\nkey = \"k\"\n",
                tls_text(dir.path())
            ),
        );
        assert_eq!(
            both.signing_files().unwrap_err(),
            SettingsError::SigningOffWithKeys
        );
        let tcp = peers(dir.path(), "key_prefix = \"s\"\ninsecure = true\n");
        assert_eq!(tcp.signing_mode(), SigningMode::On);
        assert_eq!(
            tcp.signing_files().unwrap_err(),
            SettingsError::NoSigningFiles
        );
        let named = peers(
            dir.path(),
            "key_prefix = \"s\"\ninsecure = true\n[signing]\nkey = \"/k\"\npublic_keys = \"/p\"\n",
        );
        let files = named.signing_files().unwrap().unwrap();
        assert_eq!(
            (files.key(), files.public_keys()),
            (Path::new("/k"), Path::new("/p"))
        );
        // A named file that is missing is refused as the field's file.
        let e = named.signing().unwrap_err().to_string();
        assert!(e.starts_with("signing.key = /k: cannot read it"), "{e}");
    }
}
