//! What a zenoh endpoint is told: its member id, endpoints, scouting, lease, swarm key and
//! TLS identity, and their translation into a zenoh [`::zenoh::Config`] built from
//! compiled-in defaults (no zenoh config file is read, so a rover's behaviour is what this
//! struct says). [`ZenohSettings`] is the same as a config file states it (serde).
//!
//! With [`ZenohConfig::tls`] every endpoint must be `tls/host:port` (a `tcp/` one would be
//! a way around the certificates and the access control, so it is refused), and the access
//! control of [`super::acl`] is on; without it a `tls/` endpoint is refused (zenoh would
//! fail on it without certificates).
//!
//! **Secure by default.** A settings file (a rover's peers file) must have a `[tls]` table;
//! plain `tcp/` between rovers — readable and forgeable by anyone on the network — needs
//! an explicit `insecure = true`, which [`ZenohSettings::security`] reports so that the
//! agent and the bridge warn at start and the trial records it.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use super::ZenohError;
use super::acl::access_control;
use super::signing::SigningSettings;
use super::tls::{TlsError, TlsSettings, ZenohTls, json_string};
use crate::provenance::{KeyFileError, MAX_SIGNED_FRAME};
use crate::transport::auth::{KeyError, SwarmKey};
use swarmrank_agent::wire::MAX_MESSAGE_BYTES;

/// One zenoh endpoint of a swarm.
#[derive(Debug, Clone)]
pub struct ZenohConfig {
    /// This endpoint's id in the swarm (an agent's id; the world or a coordinator pick ids
    /// no agent uses). Unique per swarm: it names the liveliness token and, with a swarm
    /// key, the replay mark receivers keep.
    pub member: u16,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`. Empty: accept no connections.
    pub listen: Vec<String>,
    /// Peers to connect to, e.g. `tcp/192.168.1.12:7447`. A peer that is not up yet is
    /// retried in the background (zenoh's peer default), so start order does not matter.
    pub connect: Vec<String>,
    /// UDP multicast scouting. Off by default: lab and lobby Wi-Fi often drops multicast, and
    /// explicit endpoints make a swarm's membership a configuration fact. Gossip over the
    /// connections that exist stays on.
    pub multicast_scouting: bool,
    /// Prefix of every key expression, e.g. `swarmrank/lobby`: a link `gbp` becomes
    /// `swarmrank/lobby/gbp`. Two swarms with different prefixes never see each other.
    pub key_prefix: String,
    /// How long a silent peer's session lives on: a peer that vanished (power, Wi-Fi) is
    /// reported as left within about this time. Keep-alives go out 4 times per lease.
    pub lease: Duration,
    /// When set, every frame on every link is sealed and checked (see
    /// [`crate::transport::auth`]); frames that fail never reach `receive`.
    pub swarm_key: Option<SwarmKey>,
    /// Largest frame accepted, before sealing (larger sends fail, larger arrivals are
    /// dropped and counted).
    pub max_frame: usize,
    /// Frames held for `receive` before the oldest is dropped (and counted): a stalled
    /// agent loses old frames rather than growing without bound.
    pub queue_frames: usize,
    /// zenoh TLS with mutual authentication and the swarm's access control (see
    /// [`super::tls`]); `None`: plain TCP.
    pub tls: Option<ZenohTls>,
}

/// Batches in each link's send queue for data (zenoh's default is 2, its maximum 16).
///
/// A publication that finds no free batch waits 1 ms and is then dropped, and the link
/// drops every later one until a batch comes back. With 2 batches, a send thread held off
/// the CPU for a few milliseconds (a loaded rover computer; the test machine running its
/// suite) lost a whole step's frames to one peer: measured on the conformance check
/// `broadcast_in_order` at load 9-14, about 1 run in 200 lost 14-40 of one sender's 40
/// frames to one receiver, with 1 batch most runs lost frames, and with 16 none of 500
/// runs did (a rate that few runs bound only loosely). Batches are allocated
/// when first needed (zenoh's lazy mode), so an idle link costs nothing more; a congested
/// one holds at most 16 x 64 KiB.
pub const TX_QUEUE_BATCHES: usize = 16;

impl ZenohConfig {
    /// Defaults: no endpoints, no multicast, a 5 s lease, no key, frames up to 8 KiB
    /// (twice the agent's message bound), 4096 queued frames.
    pub fn new(member: u16, key_prefix: impl Into<String>) -> ZenohConfig {
        ZenohConfig {
            member,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            key_prefix: key_prefix.into(),
            lease: Duration::from_secs(5),
            swarm_key: None,
            max_frame: 2 * MAX_MESSAGE_BYTES,
            queue_frames: 4096,
            tls: None,
        }
    }

    /// The key expression of link `name` (what a frame's seal authenticates as its
    /// context); publications go to [`ZenohConfig::publish_key`], subscriptions to
    /// [`ZenohConfig::subscribe_key`].
    pub fn link_key(&self, name: &str) -> String {
        format!("{}/{}", self.key_prefix, name)
    }

    /// Where this member publishes on link `name`: `<link key>/<member>`, a key of its own,
    /// so that the access control can tell members' publications apart.
    pub fn publish_key(&self, name: &str) -> String {
        format!("{}/{}", self.link_key(name), self.member)
    }

    /// What a receiver of link `name` subscribes to: every member's `<link key>/*`.
    pub fn subscribe_key(&self, name: &str) -> String {
        format!("{}/*", self.link_key(name))
    }

    /// The liveliness token of member `member`.
    pub fn alive_key(&self, member: u16) -> String {
        format!("{}/alive/{member}", self.key_prefix)
    }

    /// The expression matching every member's token.
    pub fn alive_pattern(&self) -> String {
        format!("{}/alive/*", self.key_prefix)
    }

    /// The zenoh configuration: peer mode, these endpoints, this lease, and with TLS its
    /// files and the access control.
    pub fn to_zenoh(&self) -> Result<::zenoh::Config, ZenohError> {
        let mut c = ::zenoh::Config::default();
        let lease_ms = self.lease.as_millis().max(1);
        self.check_schemes()?;
        let mut settings = vec![
            ("mode", "\"peer\"".to_string()),
            ("listen/endpoints", endpoint_list(&self.listen)?),
            ("connect/endpoints", endpoint_list(&self.connect)?),
            (
                "scouting/multicast/enabled",
                self.multicast_scouting.to_string(),
            ),
            ("transport/link/tx/lease", lease_ms.to_string()),
            ("transport/link/tx/keep_alive", "4".to_string()),
            (
                "transport/link/tx/queue/size/data",
                TX_QUEUE_BATCHES.to_string(),
            ),
        ];
        if let Some(tls) = &self.tls {
            settings.extend(tls.zenoh_settings());
            settings.push((
                "access_control",
                access_control(&self.key_prefix, &tls.members),
            ));
        }
        for (key, value) in settings {
            c.insert_json5(key, &value)
                .map_err(|e| ZenohError::Config {
                    key: key.to_string(),
                    detail: e.to_string(),
                })?;
        }
        Ok(c)
    }

    /// `tls/` endpoints with TLS and only then (see the module docs).
    fn check_schemes(&self) -> Result<(), ZenohError> {
        for e in self.listen.iter().chain(&self.connect) {
            let tls = e.starts_with("tls/");
            let detail = match (&self.tls, tls) {
                (Some(_), false) => "with [tls] every endpoint must be `tls/host:port`",
                (None, true) => "a `tls/` endpoint needs [tls] (ca, cert, key)",
                _ => continue,
            };
            return Err(ZenohError::Endpoint {
                endpoint: e.clone(),
                detail: detail.into(),
            });
        }
        Ok(())
    }
}

/// [`ZenohConfig`] as a configuration file states it (any serde format, e.g. a `[zenoh]`
/// TOML table). The key itself never sits in the file: `swarm_key_file` names a file with
/// its 64 hex digits, which can have tighter permissions than the config.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSettings {
    pub member: u16,
    pub key_prefix: String,
    #[serde(default)]
    pub listen: Vec<String>,
    #[serde(default)]
    pub connect: Vec<String>,
    #[serde(default)]
    pub multicast_scouting: bool,
    #[serde(default = "default_lease_ms")]
    pub lease_ms: u64,
    #[serde(default)]
    pub swarm_key_file: Option<PathBuf>,
    /// `[tls]`: the swarm CA, this member's certificate and key (see [`super::tls`]).
    #[serde(default)]
    pub tls: Option<TlsSettings>,
    /// Plain `tcp/` without `[tls]`: must be said explicitly (see the module docs).
    #[serde(default)]
    pub insecure: bool,
    /// `[signing]`: this member's own signing key and every member's public key, for the
    /// provenance of relayed data ([`crate::provenance`]); on by default, absent or not
    /// (see [`super::signing`]).
    #[serde(default)]
    pub signing: Option<SigningSettings>,
}

/// How the links of a settings file are protected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Security {
    /// zenoh TLS with the swarm CA, server names checked.
    Tls,
    /// zenoh TLS with the swarm CA, server names not checked (`tls.verify_name = false`).
    TlsNoNameCheck,
    /// Plain TCP (`insecure = true`).
    Insecure,
}

impl Security {
    /// The warning to print at start, if this setting deserves one.
    pub fn warning(self) -> Option<&'static str> {
        match self {
            Security::Tls => None,
            Security::TlsNoNameCheck => Some(
                "tls.verify_name = false: a rover does not check which swarm member answers \
                 at the address it dials (the CA and the access control still hold)",
            ),
            Security::Insecure => Some(
                "insecure = true: plain tcp between rovers; anyone on the network can read \
                 every visit and statistic and speak for any rover (see docs/rovers.md)",
            ),
        }
    }
}

/// Why a settings file, its key or its TLS files were refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SettingsError {
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error(transparent)]
    Tls(#[from] TlsError),
    #[error(
        "no [tls] table: rovers talk zenoh TLS with the swarm CA by default (tls.ca, \
         tls.cert, tls.key; scripts/make-swarm-certs.sh makes them); plain tcp/ needs an \
         explicit `insecure = true`"
    )]
    NoTls,
    #[error("`insecure = true` and a [tls] table: choose one")]
    InsecureWithTls,
    #[error("{path}: {detail}")]
    File { path: String, detail: String },
    #[error(transparent)]
    Signing(#[from] KeyFileError),
    #[error(
        "signing is on by default, and without [tls] there is no certificate to find its \
         files next to: name [signing] key (this rover's member-<id>.sign) and public_keys \
         (signers.toml), both made by swarmrank-certs, or say `[signing] enabled = false`"
    )]
    NoSigningFiles,
    #[error("[signing] enabled = false and key or public_keys: choose one")]
    SigningOffWithKeys,
    #[error(
        "{field} = {path}: not found (signing is on by default and looks for its files next \
         to tls.cert, where swarmrank-certs member writes them): copy it there, name the \
         file in [signing], or say `[signing] enabled = false`"
    )]
    DefaultSigningFile { field: &'static str, path: String },
}

fn default_lease_ms() -> u64 {
    5000
}

impl ZenohSettings {
    /// Reads a rover's peers file (TOML) for robot `id` of a team of `team`: `member`
    /// defaults to `id` and `tls.members` to `0..team`. What the agent opens and what the
    /// bridge's `check-config` and `run` check, so both read it the same way.
    pub fn read_peers_file(
        path: &Path,
        id: u16,
        team: u16,
    ) -> Result<ZenohSettings, SettingsError> {
        let file_err = |detail: String| SettingsError::File {
            path: path.display().to_string(),
            detail,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file_err(e.to_string()))?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| file_err(e.to_string()))?;
        table
            .entry("member")
            .or_insert_with(|| toml::Value::Integer(id.into()));
        if let Some(toml::Value::Table(tls)) = table.get_mut("tls") {
            tls.entry("members").or_insert_with(|| {
                toml::Value::Array((0..team).map(|m| toml::Value::Integer(m.into())).collect())
            });
        }
        table
            .try_into()
            .map_err(|e: toml::de::Error| file_err(e.to_string()))
    }

    /// How these settings protect the links ([`ZenohSettings::to_config`] refuses a file
    /// that says neither `[tls]` nor `insecure = true`).
    pub fn security(&self) -> Security {
        match &self.tls {
            None => Security::Insecure,
            Some(t) if t.verify_name => Security::Tls,
            Some(_) => Security::TlsNoNameCheck,
        }
    }

    /// The endpoint configuration, with the swarm key read from its file and the TLS files
    /// checked ([`ZenohTls::check`]); refused without `[tls]` unless `insecure = true`.
    pub fn to_config(&self) -> Result<ZenohConfig, SettingsError> {
        match (&self.tls, self.insecure) {
            (None, false) => return Err(SettingsError::NoTls),
            (Some(_), true) => return Err(SettingsError::InsecureWithTls),
            _ => {}
        }
        let mut c = ZenohConfig::new(self.member, self.key_prefix.clone());
        c.listen = self.listen.clone();
        c.connect = self.connect.clone();
        c.multicast_scouting = self.multicast_scouting;
        c.lease = Duration::from_millis(self.lease_ms.max(1));
        c.swarm_key = self
            .swarm_key_file
            .as_deref()
            .map(SwarmKey::from_file)
            .transpose()?;
        if let Some(t) = &self.tls {
            let tls = t.to_tls();
            tls.check(self.member)?;
            c.tls = Some(tls);
        }
        if self.signing()?.is_some() {
            // Room for a signature per claim (see `crate::provenance`).
            c.max_frame = c.max_frame.max(MAX_SIGNED_FRAME);
        }
        Ok(c)
    }
}

/// A JSON array of validated endpoint strings.
fn endpoint_list(endpoints: &[String]) -> Result<String, ZenohError> {
    let mut items = Vec::with_capacity(endpoints.len());
    for e in endpoints {
        ::zenoh::config::EndPoint::from_str(e).map_err(|err| ZenohError::Endpoint {
            endpoint: e.clone(),
            detail: err.to_string(),
        })?;
        if e.chars().any(char::is_control) {
            return Err(ZenohError::Endpoint {
                endpoint: e.clone(),
                detail: "control character".into(),
            });
        }
        items.push(json_string(e));
    }
    Ok(format!("[{}]", items.join(",")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setting_file::SettingFileError;

    #[test]
    fn keys_and_zenoh_config() {
        let mut c = ZenohConfig::new(3, "swarmrank/lobby");
        assert_eq!(c.link_key("down/3"), "swarmrank/lobby/down/3");
        assert_eq!(c.alive_key(3), "swarmrank/lobby/alive/3");
        c.listen = vec!["tcp/127.0.0.1:17447".into()];
        c.connect = vec!["tcp/127.0.0.1:17448".into()];
        assert!(c.to_zenoh().is_ok());
        c.connect = vec!["not an endpoint".into()];
        assert!(matches!(c.to_zenoh(), Err(ZenohError::Endpoint { .. })));
        c.connect = vec!["tls/127.0.0.1:17448".into()];
        match c.to_zenoh() {
            Err(ZenohError::Endpoint { detail, .. }) => assert!(detail.contains("needs [tls]")),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn per_member_keys() {
        let c = ZenohConfig::new(3, "swarmrank/lobby");
        assert_eq!(c.publish_key("gbp"), "swarmrank/lobby/gbp/3");
        assert_eq!(c.subscribe_key("gbp"), "swarmrank/lobby/gbp/*");
    }

    #[test]
    fn settings_read_the_key_file() {
        let path = std::env::temp_dir().join(format!("swarmrank-zkey-{}", std::process::id()));
        crate::transport::secret_file::write_private(&path, "ab".repeat(32).as_bytes()).unwrap();
        let mut s = ZenohSettings {
            member: 2,
            key_prefix: "swarmrank/lobby".into(),
            listen: vec!["tcp/0.0.0.0:7447".into()],
            connect: vec![],
            multicast_scouting: false,
            lease_ms: 2000,
            swarm_key_file: Some(path.clone()),
            tls: None,
            insecure: true,
            signing: Some(SigningSettings {
                enabled: false,
                ..SigningSettings::default()
            }),
        };
        let c = s.to_config().unwrap();
        assert_eq!(c.swarm_key, Some(SwarmKey::from_bytes([0xab; 32])));
        assert_eq!((c.member, c.lease), (2, Duration::from_secs(2)));
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(
            s.to_config(),
            Err(SettingsError::Key(KeyError::Io { .. }))
        ));
        s.swarm_key_file = None;
        assert_eq!(s.to_config().unwrap().swarm_key, None);
    }

    /// `[signing]`: the rover's key must be the one the public keys file lists for it; the
    /// frame bound grows to fit the signatures.
    #[test]
    fn signing_keys_are_checked_against_the_public_keys() {
        use crate::provenance::{write_member_key, write_public_keys};
        let dir = tempfile::tempdir().unwrap();
        let (k0, _) = write_member_key(dir.path(), 0).unwrap();
        let (k1, p1) = write_member_key(dir.path(), 1).unwrap();
        let (public_keys, _) = write_public_keys(dir.path()).unwrap();
        let mut s = ZenohSettings {
            member: 1,
            key_prefix: "swarmrank/lobby".into(),
            listen: vec![],
            connect: vec![],
            multicast_scouting: false,
            lease_ms: 2000,
            swarm_key_file: None,
            tls: None,
            insecure: true,
            signing: Some(SigningSettings {
                key: Some(k1),
                public_keys: Some(public_keys.clone()),
                enabled: true,
            }),
        };
        let (key, keys) = s.signing().unwrap().unwrap();
        assert_eq!((key.public(), keys.get(1)), (p1, Some(&p1)));
        assert_eq!(s.to_config().unwrap().max_frame, MAX_SIGNED_FRAME);
        s.signing = Some(SigningSettings {
            key: Some(k0),
            public_keys: Some(public_keys),
            enabled: true,
        });
        match s.signing() {
            Err(SettingsError::Signing(KeyFileError::File(SettingFileError::Invalid {
                field,
                detail,
                ..
            }))) => {
                assert_eq!(field, "signing.public_keys");
                assert!(detail.contains("member 1's public key"), "{detail}");
            }
            other => panic!("{other:?}"),
        }
        // On by default: no [signing] and no certificate to find the files next to.
        s.signing = None;
        assert_eq!(s.to_config().unwrap_err(), SettingsError::NoSigningFiles);
        s.signing = Some(SigningSettings {
            enabled: false,
            ..SigningSettings::default()
        });
        assert_eq!(s.to_config().unwrap().max_frame, 2 * MAX_MESSAGE_BYTES);
    }

    /// A peers file without [tls] is refused unless it says `insecure = true`; both at once
    /// are refused too; the defaults for member and tls.members come from the rover.
    #[test]
    fn tls_by_default_and_insecure_only_when_said() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("peers.toml");
        let write = |text: &str| std::fs::write(&path, text).unwrap();
        write("key_prefix = \"s\"\nlisten = [\"tcp/127.0.0.1:1\"]\n");
        let s = ZenohSettings::read_peers_file(&path, 2, 4).unwrap();
        assert_eq!((s.member, s.security()), (2, Security::Insecure));
        assert_eq!(s.to_config().unwrap_err(), SettingsError::NoTls);
        write("key_prefix = \"s\"\ninsecure = true\n[signing]\nenabled = false\n");
        let s = ZenohSettings::read_peers_file(&path, 2, 4).unwrap();
        assert!(s.to_config().is_ok());
        assert!(Security::Insecure.warning().unwrap().contains("plain tcp"));
        write(
            "key_prefix = \"s\"\ninsecure = true\n[tls]\nca = \"a\"\ncert = \"b\"\nkey = \"c\"\n",
        );
        let s = ZenohSettings::read_peers_file(&path, 2, 4).unwrap();
        assert_eq!(s.tls.as_ref().unwrap().members, vec![0, 1, 2, 3]);
        assert_eq!(s.security(), Security::Tls);
        assert_eq!(s.to_config().unwrap_err(), SettingsError::InsecureWithTls);
        write("key_prefix = 3\n");
        assert!(matches!(
            ZenohSettings::read_peers_file(&path, 0, 1),
            Err(SettingsError::File { .. })
        ));
    }
}
