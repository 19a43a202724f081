//! `swarmrank-certs`: a swarm's TLS certificates (a thin shell over
//! `swarmrank_protocol::transport::zenoh::certs`; `scripts/make-swarm-certs.sh` runs it).
//!
//! ```text
//! swarmrank-certs ca --out DIR [--name NAME] [--days N]
//! swarmrank-certs member --ca DIR --member ID [--host H]... [--out DIR] [--days N | --expired]
//! swarmrank-certs signers --dir DIR
//! ```
//!
//! `ca` writes `DIR/ca.pem` and `DIR/ca.key` (mode 0600; keep it off the rovers); `member`
//! writes `member-ID.pem` and `member-ID.key` (CN `member-ID`) signed by the CA of `--ca`,
//! into `--out` (default: the CA's folder), the member's own Ed25519 signing key
//! `member-ID.sign` (mode 0600; the provenance of the data it originates, docs/rovers.md),
//! and rewrites `signers.toml` there: every `member-*.sign`'s public key in that folder, the
//! file every rover gets. A rover signs by default with these two files next to its
//! certificate (the peers file's `[signing]`). `signers` rewrites `DIR/signers.toml` alone
//! (after copying keys in from elsewhere). Default validity: CA 365 days, member 30 days.
//! `--host` (repeatable) adds an IP address or DNS name its peers dial it at: connecting
//! rovers check it (server-name check), so a certificate without the rover's address is
//! refused by them unless they set `tls.verify_name = false`.
//! `--expired` makes a certificate that expired an hour ago (to see a rover refused).
//! zenoh checks no revocation list, so there is no revoke: see docs/rovers.md.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use swarmrank_protocol::provenance::{write_member_key, write_public_keys};
use swarmrank_protocol::transport::zenoh::certs::{SwarmCa, Validity};

const USAGE: &str = "usage: swarmrank-certs ca --out DIR [--name NAME] [--days N]
       swarmrank-certs member --ca DIR --member ID [--host H]... [--out DIR] [--days N | --expired]
       swarmrank-certs signers --dir DIR";

#[derive(Default)]
struct Args {
    out: Option<PathBuf>,
    ca: Option<PathBuf>,
    name: Option<String>,
    days: Option<u32>,
    member: Option<u16>,
    hosts: Vec<String>,
    expired: bool,
    dir: Option<PathBuf>,
}

fn parse(rest: &[String]) -> Result<Args> {
    let mut a = Args::default();
    let mut it = rest.iter();
    while let Some(flag) = it.next() {
        if flag == "--expired" {
            a.expired = true;
            continue;
        }
        let value = it
            .next()
            .with_context(|| format!("{flag} needs a value\n{USAGE}"))?;
        match flag.as_str() {
            "--out" => a.out = Some(value.into()),
            "--ca" => a.ca = Some(value.into()),
            "--dir" => a.dir = Some(value.into()),
            "--name" => a.name = Some(value.clone()),
            "--host" => a.hosts.push(value.clone()),
            "--days" => a.days = Some(value.parse().with_context(|| format!("--days {value}"))?),
            "--member" => {
                a.member = Some(value.parse().with_context(|| format!("--member {value}"))?)
            }
            _ => bail!("unknown flag {flag}\n{USAGE}"),
        }
    }
    Ok(a)
}

fn run() -> Result<()> {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let (verb, rest) = argv.split_first().with_context(|| USAGE.to_string())?;
    let a = parse(rest)?;
    match verb.as_str() {
        "ca" => {
            let out = a
                .out
                .with_context(|| format!("ca needs --out DIR\n{USAGE}"))?;
            let name = a.name.unwrap_or_else(|| "swarmrank swarm CA".into());
            let ca = SwarmCa::generate(&name, a.days.unwrap_or(365))?;
            ca.write(&out)?;
            println!("{}", out.join("ca.pem").display());
        }
        "member" => {
            let ca_dir =
                a.ca.with_context(|| format!("member needs --ca DIR\n{USAGE}"))?;
            let member = a
                .member
                .with_context(|| format!("member needs --member ID\n{USAGE}"))?;
            if a.expired && a.days.is_some() {
                bail!("--expired and --days exclude each other");
            }
            let validity = if a.expired {
                Validity::Expired
            } else {
                Validity::Days(a.days.unwrap_or(30))
            };
            let ca = SwarmCa::load(&ca_dir)
                .with_context(|| format!("loading the CA in {}", ca_dir.display()))?;
            let out = a.out.unwrap_or(ca_dir);
            if a.hosts.is_empty() {
                eprintln!(
                    "swarmrank-certs: note: no --host: peers that check server names will \
                     refuse member {member} at any address"
                );
            }
            let (cert, key) = ca.write_member(&out, member, validity, &a.hosts)?;
            let (sign, _) = write_member_key(&out, member)?;
            let (signers, _) = write_public_keys(&out)?;
            println!(
                "{}\n{}\n{}\n{}",
                cert.display(),
                key.display(),
                sign.display(),
                signers.display()
            );
        }
        "signers" => {
            let dir = a
                .dir
                .with_context(|| format!("signers needs --dir DIR\n{USAGE}"))?;
            let (path, _) = write_public_keys(&dir)?;
            println!("{}", path.display());
        }
        _ => bail!("unknown command {verb}\n{USAGE}"),
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "swarmrank-certs: {}",
                swarmrank_agent::error_text::describe(e.as_ref())
            );
            ExitCode::FAILURE
        }
    }
}
