//! A sweep over fusion modes writes `fusion-rule.csv` (where mode gbp is at least as accurate
//! as the replica), and `swarmrank sweep --fusion-rule DIR` re-checks it from `summary.csv`
//! alone: the same rows, then the count; a folder without both modes is refused.

use std::path::Path;
use std::process::{Command, Output};

use swarmrank_coordinator::sweep::fusion_rule::{MSE_FACTOR, TAU_SLACK};
use swarmrank_coordinator::sweep::summary::read_summary_csv;

const EXP: &str = r#"
name = "rule"
runs = 2
[base]
map = "lobby"
agents = 4
steps = 200
[base.consensus]
stop_at_consensus = false
evaluate_at = "end"
[axes]
fusion = ["replica", "gbp"]
loss = [0.0, 0.5]
"#;

fn swarmrank(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_swarmrank"))
        .args(args)
        .output()
        .expect("swarmrank starts")
}

fn sweep(dir: &Path, text: &str) -> std::path::PathBuf {
    let exp = dir.join("exp.toml");
    std::fs::write(&exp, text).unwrap();
    let out = dir.join("out");
    let o = swarmrank(&[
        "sweep",
        exp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "1",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

#[test]
fn the_sweep_and_the_recheck_give_the_same_verdicts_from_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = sweep(dir.path(), EXP);
    let written = std::fs::read_to_string(out.join("fusion-rule.csv")).unwrap();
    let o = swarmrank(&["sweep", "--fusion-rule", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8(o.stdout).unwrap();
    let (table, count) = printed.trim_end().rsplit_once('\n').unwrap();
    assert_eq!(format!("{table}\n"), written);
    // The oracle: the rule applied by hand to summary.csv's GBP-estimator medians.
    let summary = read_summary_csv(&out.join("summary.csv")).unwrap();
    let median = |fusion: &str, loss: f64| {
        let r = summary
            .iter()
            .find(|r| r.estimator == "gbp" && r.fusion == fusion && r.loss == loss)
            .unwrap();
        (
            r.kendall_vs_centralised_mean_median.unwrap(),
            r.mse_median.unwrap(),
        )
    };
    let header: Vec<&str> = table.lines().next().unwrap().split(',').collect();
    let field = |line: &str, name: &str| -> String {
        let i = header.iter().position(|h| *h == name).unwrap();
        line.split(',').nth(i).unwrap().to_owned()
    };
    let mut held = 0;
    let lines: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(lines.len(), 2, "one verdict per loss: {table}");
    for (line, loss) in lines.iter().zip([0.0, 0.5]) {
        let ((tr, mr), (tg, mg)) = (median("replica", loss), median("gbp", loss));
        let holds = tg >= tr - TAU_SLACK && mg <= MSE_FACTOR * mr;
        held += usize::from(holds);
        assert_eq!(field(line, "loss").parse::<f64>(), Ok(loss));
        assert_eq!(field(line, "holds"), holds.to_string(), "{line}");
        for (name, want) in [
            ("kendall_replica", tr),
            ("kendall_gbp", tg),
            ("mse_replica", mr),
            ("mse_gbp", mg),
        ] {
            assert_eq!(field(line, name).parse::<f64>(), Ok(want), "{name}: {line}");
        }
    }
    assert!(
        count.contains(&format!(" {held} of 2 conditions")),
        "{count}"
    );
}

#[test]
fn a_folder_without_both_modes_or_without_a_summary_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let one_mode = EXP.replace(r#"fusion = ["replica", "gbp"]"#, r#"fusion = ["gbp"]"#);
    let out = sweep(dir.path(), &one_mode);
    assert!(!out.join("fusion-rule.csv").exists());
    let o = swarmrank(&["sweep", "--fusion-rule", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("summary.csv: no condition with the GBP estimator in both fusion modes"));
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = swarmrank(&["sweep", "--fusion-rule", empty.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("empty/summary.csv"), "{e}");
}
