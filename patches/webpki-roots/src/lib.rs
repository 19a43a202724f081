//! No public web roots: swarmrank's replacement for crates.io's `webpki-roots` (the
//! workspace's `[patch.crates-io]`).
//!
//! zenoh 1.10's TLS client (`zenoh-link-tls`, and `zenoh-link-commons` for QUIC) always adds
//! `webpki_roots::TLS_SERVER_ROOTS` (Mozilla's ~150 public CAs) to the roots it trusts for a
//! server's certificate, next to the configured `root_ca_certificate`, and has no setting to
//! leave them out. A rover must trust only its swarm's CA: with this crate the list is empty,
//! so the only trust anchor left is the swarm CA. Nothing else in the workspace talks to the
//! web over TLS. `protocol`'s test `no_public_web_roots_are_compiled_in` fails if this patch
//! is ever dropped.

#![no_std]
#![forbid(unsafe_code)]

use pki_types::TrustAnchor;

/// Empty on purpose (see the crate docs).
pub const TLS_SERVER_ROOTS: &[TrustAnchor<'static>] = &[];
