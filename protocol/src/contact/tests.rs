use super::*;

fn arrive(node: u32, value: f64) -> Visit {
    Visit::Arrive {
        node,
        value,
        pose_var: 0.25,
    }
}

fn start(node: u32, value: Option<f64>, pose_var: f64) -> Visit {
    Visit::Start {
        node,
        value,
        pose_var,
    }
}

#[test]
fn nothing_is_owed_before_a_visit_is_sent() {
    let mut c = VisitChannel::new(50);
    assert_eq!(c.due(1_000), None);
    assert_eq!(c.answer(0), None);
    assert_eq!(c.next_resend(), None);
}

#[test]
fn an_unanswered_visit_is_resent_every_period_from_its_last_send() {
    let mut c = VisitChannel::new(50);
    c.sent(7, arrive(3, -60.0), 7);
    assert_eq!(c.next_resend(), Some(57));
    assert_eq!(c.due(56), None, "not before the period");
    let u = c.due(57).expect("due at the period");
    assert_eq!((u.step, u.visit, u.sent_at), (7, arrive(3, -60.0), 57));
    assert_eq!(c.due(57), None, "the schedule restarts at the re-send");
    assert_eq!(c.due(106), None);
    assert_eq!(
        c.due(200).map(|u| u.sent_at),
        Some(200),
        "late polls send once"
    );
    assert_eq!(c.due(249), None);
}

#[test]
fn a_clock_behind_the_send_time_never_resends() {
    let mut c = VisitChannel::new(5000);
    c.sent(1, arrive(0, -1.0), 10_000);
    assert_eq!(c.due(9_000), None);
}

#[test]
fn replies_are_matched_by_step_and_taken_once() {
    let mut c = VisitChannel::new(50);
    c.sent(4, arrive(2, -50.0), 4);
    assert_eq!(c.answer(3), None, "a reply for another step");
    assert!(c.unanswered().is_some());
    assert_eq!(c.answer(4).map(|u| u.visit), Some(arrive(2, -50.0)));
    assert_eq!(c.answer(4), None, "a duplicate reply finds nothing");
    assert_eq!(c.due(10_000), None);
}

#[test]
fn a_newer_visit_replaces_the_unanswered_one_and_clear_forgets_it() {
    let mut c = VisitChannel::new(50);
    c.sent(4, arrive(2, -50.0), 4);
    c.sent(9, arrive(5, -40.0), 9);
    assert_eq!(c.answer(4), None);
    assert_eq!(c.unanswered().map(|u| u.step), Some(9));
    c.clear();
    assert_eq!(c.answer(9), None);
    c.sent(10, arrive(5, -40.0), 10);
    assert_eq!(c.take().map(|u| u.step), Some(10));
    assert_eq!(c.unanswered(), None);
}

#[test]
fn the_gate_opens_on_hello_and_tells_incarnations_apart() {
    let mut g = HelloGate::default();
    assert!(!g.is_open());
    assert_eq!(g.on_hello(10), Hello::First);
    assert!(g.is_open());
    assert_eq!(g.on_hello(10), Hello::Repeat);
    g.close();
    assert!(!g.is_open(), "closed until the next hello");
    assert_eq!(g.on_hello(11), Hello::NewIncarnation);
    assert!(g.is_open());
}

#[test]
fn the_gate_refuses_a_pid_the_supervisor_did_not_start() {
    let mut g = HelloGate::default();
    g.expect(10);
    assert_eq!(g.on_hello(9), Hello::Refused);
    assert!(!g.is_open());
    assert_eq!(g.on_hello(10), Hello::First);
    assert_eq!(g.on_hello(11), Hello::Refused, "a stale process stays out");
    g.expect(11);
    assert_eq!(g.on_hello(11), Hello::NewIncarnation);
}

#[test]
fn first_visit_rules_differ_only_on_an_arrival() {
    for rule in [FirstVisit::AsIs, FirstVisit::Start] {
        assert_eq!(rule.visit(None, 6, 0.5), start(6, None, 0.5), "{rule:?}");
        let s = start(2, Some(-3.0), 0.1);
        assert_eq!(rule.visit(Some(s), 6, 0.5), s, "{rule:?}: a start stays");
    }
    assert_eq!(
        FirstVisit::AsIs.visit(Some(arrive(4, -70.0)), 6, 0.5),
        arrive(4, -70.0)
    );
    assert_eq!(
        FirstVisit::Start.visit(Some(arrive(4, -70.0)), 6, 0.5),
        start(4, Some(-70.0), 0.25),
        "the arrival's node, value and pose variance"
    );
}

#[test]
fn a_contact_starts_each_incarnation_and_asks_a_new_one_again() {
    let mut c = AgentContact::new(5000, FirstVisit::Start);
    c.expect(10);
    assert!(!c.greeted());
    assert_eq!(c.on_hello(10), Hello::First);
    assert!(c.greeted() && !c.started());
    assert_eq!(c.send(1, arrive(4, -50.0), 0), start(4, Some(-50.0), 0.25));
    assert!(c.started() && c.awaiting());
    assert_eq!(c.due(4999), None);
    assert_eq!(
        c.due(5000).map(|u| u.visit),
        Some(start(4, Some(-50.0), 0.25))
    );
    assert!(c.answer(1).is_some());
    assert_eq!(c.send(2, arrive(3, -45.0), 6000), arrive(3, -45.0));
    // The process dies before answering; its successor says hello.
    c.expect(11);
    assert_eq!(c.on_hello(10), Hello::Refused);
    assert_eq!(c.on_hello(11), Hello::NewIncarnation);
    assert!(!c.started());
    assert_eq!(c.take_unanswered(), Some(arrive(3, -45.0)));
    assert!(!c.awaiting());
    assert_eq!(
        c.send(9, arrive(3, -45.0), 7000),
        start(3, Some(-45.0), 0.25)
    );
    assert_eq!(c.idle_start(8), start(8, None, 0.0));
}
