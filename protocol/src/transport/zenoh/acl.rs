//! The swarm's zenoh access control (`access_control` of the zenoh config), on every member
//! of a TLS swarm: default deny, subjects by certificate common name, and a member may only
//! publish on its own key expressions.
//!
//! Every publication of member `m` goes to `<prefix>/<link>/<m>` and every liveliness token
//! is `<prefix>/alive/<m>` (see [`super`]), so "its own keys" are `<prefix>/**/<m>`. Each
//! member enforces the rules on the links it has (zenoh's interceptors run per transport):
//!
//! * **ingress** — `put` and `liveliness_token` from the link of `member-<m>` only on
//!   `<prefix>/**/<m>`: a rover that publishes on another rover's key is dropped by every
//!   receiver, before any subscriber sees it;
//! * **egress** — `put` and `liveliness_token` on `<prefix>/**` only towards members, so a
//!   member never sends the swarm's data to a peer whose certificate names no member (the
//!   TLS client also trusts the public web roots zenoh loads for server certificates; such a
//!   peer gets nothing, and nothing it sends is let in);
//! * **both ways** — declaring subscribers and liveliness subscribers, liveliness queries
//!   and replies on `<prefix>/**` between members.
//!
//! Anything else, from anyone, on any key, is denied. zenoh logs each denial at `trace`
//! level only and counts them only with its `stats` feature (not built here), so a
//! refusal shows as a frame that never arrives (see the tests in
//! `protocol/tests/transport_conformance/zenoh_tls.rs`).

use super::tls::{common_name, json_string};

/// The `access_control` value (JSON5) for swarm `members` under `key_prefix`.
pub fn access_control(key_prefix: &str, members: &[u16]) -> String {
    let all_keys = json_string(&format!("{key_prefix}/**"));
    let subject_ids: Vec<String> = members
        .iter()
        .map(|&m| json_string(&common_name(m)))
        .collect();
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for &m in members {
        let cn = json_string(&common_name(m));
        let own = json_string(&format!("{key_prefix}/**/{m}"));
        let rule = json_string(&format!("own-{m}"));
        rules.push(format!(
            "{{id:{rule},messages:[\"put\",\"liveliness_token\"],flows:[\"ingress\"],\
             permission:\"allow\",key_exprs:[{own}]}}"
        ));
        subjects.push(format!("{{id:{cn},cert_common_names:[{cn}]}}"));
        policies.push(format!("{{rules:[{rule}],subjects:[{cn}]}}"));
    }
    rules.push(format!(
        "{{id:\"to-members\",messages:[\"put\",\"liveliness_token\"],flows:[\"egress\"],\
         permission:\"allow\",key_exprs:[{all_keys}]}}"
    ));
    rules.push(format!(
        "{{id:\"declarations\",messages:[\"declare_subscriber\",\
         \"declare_liveliness_subscriber\",\"liveliness_query\",\"reply\"],\
         flows:[\"ingress\",\"egress\"],permission:\"allow\",key_exprs:[{all_keys}]}}"
    ));
    policies.push(format!(
        "{{rules:[\"to-members\",\"declarations\"],subjects:[{}]}}",
        subject_ids.join(",")
    ));
    format!(
        "{{enabled:true,default_permission:\"deny\",rules:[{}],subjects:[{}],policies:[{}]}}",
        rules.join(","),
        subjects.join(","),
        policies.join(",")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact policy for two members, and zenoh accepts it.
    #[test]
    fn two_members_policy_is_exact_and_accepted() {
        let acl = access_control("sr/lobby", &[0, 1]);
        assert_eq!(
            acl,
            "{enabled:true,default_permission:\"deny\",rules:[\
             {id:\"own-0\",messages:[\"put\",\"liveliness_token\"],flows:[\"ingress\"],permission:\"allow\",key_exprs:[\"sr/lobby/**/0\"]},\
             {id:\"own-1\",messages:[\"put\",\"liveliness_token\"],flows:[\"ingress\"],permission:\"allow\",key_exprs:[\"sr/lobby/**/1\"]},\
             {id:\"to-members\",messages:[\"put\",\"liveliness_token\"],flows:[\"egress\"],permission:\"allow\",key_exprs:[\"sr/lobby/**\"]},\
             {id:\"declarations\",messages:[\"declare_subscriber\",\"declare_liveliness_subscriber\",\"liveliness_query\",\"reply\"],flows:[\"ingress\",\"egress\"],permission:\"allow\",key_exprs:[\"sr/lobby/**\"]}],\
             subjects:[{id:\"member-0\",cert_common_names:[\"member-0\"]},{id:\"member-1\",cert_common_names:[\"member-1\"]}],\
             policies:[{rules:[\"own-0\"],subjects:[\"member-0\"]},{rules:[\"own-1\"],subjects:[\"member-1\"]},\
             {rules:[\"to-members\",\"declarations\"],subjects:[\"member-0\",\"member-1\"]}]}"
        );
        let mut c = ::zenoh::Config::default();
        c.insert_json5("access_control", &acl)
            .expect("zenoh takes it");
    }
}
