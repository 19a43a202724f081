//! The files a test rover's bridge reads: its bridge TOML and its zenoh peers file.

use std::path::{Path, PathBuf};

use swarmrank_protocol::provenance::{
    PUBLIC_KEYS_FILE, member_sign_file, write_member_key, write_public_keys,
};
use swarmrank_protocol::transport::secret_file::write_private;
use swarmrank_protocol::transport::zenoh::ZenohTls;
use swarmrank_protocol::transport::zenoh::certs::{SwarmCa, Validity, tls_pair_for};

use super::{KAPPA, ROVERS, SIGMA_DB};

/// A zenoh peers file: listen and connect endpoints (`tls/ADDR:PORT`), the swarm's key
/// prefix and swarm key, a 2 s lease and the rover's certificate (`tls.members` left to the
/// agent: the team), as a rover of a real swarm has them. No `[signing]` table: the rover
/// signs by default, with the files [`rover_tls`] put next to its certificate.
pub fn peers_text(
    listen: &[String],
    connect: &[String],
    key_prefix: &str,
    key_file: &Path,
    tls: &ZenohTls,
) -> String {
    let list = |v: &[String]| {
        v.iter()
            .map(|e| format!("\"{e}\""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "key_prefix = \"{key_prefix}\"\nlisten = [{}]\nconnect = [{}]\n\
         lease_ms = 2000\nswarm_key_file = \"{}\"\n\n[tls]\nca = \"{}\"\ncert = \"{}\"\n\
         key = \"{}\"\n",
        list(listen),
        list(connect),
        key_file.display(),
        tls.ca.display(),
        tls.cert.display(),
        tls.key.display(),
    )
}

/// One rover's `[signing]` files.
pub struct RoverSigning {
    pub key: PathBuf,
    pub public_keys: PathBuf,
}

/// A signing key per rover and the public keys file, under `dir`, as `swarmrank-certs`
/// makes them.
pub fn swarm_signing(dir: &Path) -> Vec<RoverSigning> {
    std::fs::create_dir_all(dir).expect("signing folder");
    let keys: Vec<PathBuf> = (0..ROVERS)
        .map(|r| write_member_key(dir, r as u16).expect("signing key").0)
        .collect();
    let (public_keys, _) = write_public_keys(dir).expect("public keys");
    keys.into_iter()
        .map(|key| RoverSigning {
            key,
            public_keys: public_keys.clone(),
        })
        .collect()
}

/// Rover `robot`'s certificate from `ca` for the addresses its peers dial (`hosts`),
/// written under `dir`, with its signing key and the public keys file next to it (as an
/// operator hands out `swarmrank-certs`' files, where the rover looks for them by default).
pub fn rover_tls(
    dir: &Path,
    ca: &SwarmCa,
    robot: usize,
    hosts: &[String],
    signing: &RoverSigning,
) -> ZenohTls {
    let tls = tls_pair_for(
        &dir.join("tls"),
        ca,
        robot as u16,
        &[],
        Validity::Days(1),
        hosts,
    )
    .expect("rover certificate");
    let beside = tls.cert.parent().expect("the certificate's folder");
    let key = std::fs::read(&signing.key).expect("signing key");
    write_private(&beside.join(member_sign_file(robot as u16)), &key).expect("signing key");
    std::fs::copy(&signing.public_keys, beside.join(PUBLIC_KEYS_FILE)).expect("public keys");
    tls
}

/// One rover's bridge.
pub struct BridgeFile<'a> {
    pub robot: usize,
    /// The fake XBee's pty.
    pub port: &'a str,
    /// The mock rosbridge's websocket.
    pub url: &'a str,
    pub name: &'a str,
    /// The iceoryx2 prefix (empty: the bridge's per-rover default).
    pub prefix: &'a str,
    /// The zenoh peers file (empty: iceoryx2 only).
    pub peers: &'a str,
    /// Holds `state/` and `trials/`.
    pub root: &'a Path,
    pub agent: &'a Path,
    /// `[agent] fusion`: "replica" or "gbp".
    pub fusion: &'a str,
}

impl BridgeFile<'_> {
    pub fn text(&self) -> String {
        format!(
            r#"[serial]
port = "{port}"
beacon = "0013A20040A1B2C3"

[rosbridge]
url = "{url}"
pose_topic = "/merged_odom"
pose_type = "odometry"

[arrival]
radius_m = 0.3
dwell_s = 0.6
leave_margin_m = 0.1

[patrol]
map = "lobby"
robot = {robot}
strategy = "sebs"
speed_mps = 2.0

[swarm]
name = "{name}"
size = {ROVERS}
seed = 7
prefix = "{prefix}"

[agent]
binary = "{agent}"
state_dir = "{state}"
tick_hz = 10.0
measurement_sigma_db = {SIGMA_DB}
kappa = {KAPPA}
# The emulated rovers report a pose covariance (0.01 m² per axis), which a pose-aware model
# would use to widen rows by the field's gradient; the naive model keeps the agents' unaries
# the table's totals, so the end of this test can compare them with the recording exactly.
attribution = "naive"
fusion = "{fusion}"
peers = "{peers}"

[trial]
dir = "{trials}"
flush_s = 0.5
"#,
            port = self.port,
            url = self.url,
            robot = self.robot,
            name = self.name,
            prefix = self.prefix,
            peers = self.peers,
            fusion = self.fusion,
            agent = self.agent.display(),
            state = self.root.join("state").display(),
            trials = self.root.join("trials").display(),
        )
    }
}
