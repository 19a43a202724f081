//! The series of a sweep figure, keyed so the figure can be faceted: a series is a facet
//! (patrol, plus the map and any other condition that applies to every estimator and is not
//! on x), an estimator, and a model variant (κ, robust kernel, GBP schedule, precision,
//! attribution: the settings the baselines ignore). Panels then hold one facet each (split
//! further past six series), the legend names estimator and variant only, and the style
//! follows estimator and variant, so one look means one thing in every panel.

use super::summary::SummaryRow;
use crate::figures::facet::split_facets;
use crate::figures::style::{SeriesStyle, estimator_rank, is_baseline};
use crate::figures::{Panel, Series};

/// The setting on the x axis, which is then no part of a series' identity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XVar {
    /// Mis-ordering level (σ when no level was given): Figure 3.
    Noise,
    Loss,
    Range,
    PoseError,
    Scenario,
}

/// Which facet, estimator and variant a summary row belongs to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeriesId {
    pub facet: String,
    pub estimator: String,
    /// Empty for the baselines and when no model setting varies.
    pub variant: String,
}

impl SeriesId {
    /// The legend label: estimator and variant (the facet is in the panel's caption).
    pub fn label(&self) -> String {
        if self.variant.is_empty() {
            self.estimator.clone()
        } else {
            format!("{} {}", self.estimator, self.variant)
        }
    }
}

/// A range for labels: metres, or "global".
pub fn range_label(r: Option<f64>) -> String {
    r.map_or_else(|| "global".to_owned(), |m| m.to_string())
}

/// `label` of a row when `on`, for the parts of a facet or variant name.
type Part<'a> = (bool, &'a dyn Fn(&SummaryRow) -> String);

/// The series identity of every row. Only settings that vary over `rows` appear in a name.
pub fn series_ids(rows: &[SummaryRow], x: XVar) -> Vec<SeriesId> {
    let Some(first) = rows.first() else {
        return Vec::new();
    };
    let varies = |f: &dyn Fn(&SummaryRow) -> String| rows.iter().any(|r| f(r) != f(first));
    let map = |r: &SummaryRow| r.map.clone();
    let agents = |r: &SummaryRow| format!("N={}", r.agents);
    let noise = |r: &SummaryRow| {
        r.misorder
            .map_or(format!("σ={}", r.sigma), |m| format!("{}%", 100.0 * m))
    };
    let eps = |r: &SummaryRow| format!("ε={}", r.epsilon);
    let loss = |r: &SummaryRow| format!("loss={}", r.loss);
    let range = |r: &SummaryRow| format!("range={}", range_label(r.range_m));
    let pose = |r: &SummaryRow| format!("pose σ={} m", r.pose_sigma_m);
    let scenario = |r: &SummaryRow| format!("[{}]", r.scenario);
    let kappa = |r: &SummaryRow| format!("κ={}", r.kappa);
    let robust = |r: &SummaryRow| format!("robust={}", r.robust);
    let iters = |r: &SummaryRow| format!("it={}", r.gbp_iterations);
    let precision = |r: &SummaryRow| {
        let p = if r.precision == "inverse-variance" {
            "1/σ²"
        } else {
            r.precision.as_str()
        };
        format!("p={p}")
    };
    let attribution = |r: &SummaryRow| r.attribution.clone();
    let fusion = |r: &SummaryRow| format!("fusion={}", r.fusion);
    // Fusion is a facet, not a variant: it changes what the baselines are computed from
    // too, and without it rows of both modes would share (and drop) one line.
    let facet_parts: [Part; 9] = [
        (varies(&map), &map),
        (varies(&agents), &agents),
        (x != XVar::Noise && varies(&noise), &noise),
        (varies(&eps), &eps),
        (x != XVar::Loss && varies(&loss), &loss),
        (x != XVar::Range && varies(&range), &range),
        (x != XVar::PoseError && varies(&pose), &pose),
        (x != XVar::Scenario && varies(&scenario), &scenario),
        (varies(&fusion), &fusion),
    ];
    let variant_parts: [Part; 5] = [
        (varies(&kappa), &kappa),
        (varies(&robust), &robust),
        (varies(&iters), &iters),
        (varies(&precision), &precision),
        (varies(&attribution), &attribution),
    ];
    let join = |parts: &[Part], r: &SummaryRow| -> Vec<String> {
        parts.iter().filter(|p| p.0).map(|p| p.1(r)).collect()
    };
    rows.iter()
        .map(|r| {
            let mut facet = join(&facet_parts, r);
            // The patrol heads the facet, after the map.
            let at = usize::from(facet_parts[0].0);
            facet.insert(at, r.patrol.to_uppercase());
            let variant = if is_baseline(&r.estimator) {
                String::new()
            } else {
                join(&variant_parts, r).join(" ")
            };
            SeriesId {
                facet: facet.join(" · "),
                estimator: r.estimator.clone(),
                variant,
            }
        })
        .collect()
}

/// One series: its identity, style and rows (one per x, sorted by x).
pub struct Grouped<'a> {
    pub id: SeriesId,
    pub style: SeriesStyle,
    pub rows: Vec<&'a SummaryRow>,
}

/// Groups `rows` by series (a row whose x a series already has is skipped: baselines repeated
/// over a GBP-only setting are one series, not copies). Facets keep their first-appearance
/// order; within a facet, series go baselines, GBP, exact, and in first appearance for ties.
/// Variants are ranked in that order over the whole figure, so one variant has one colour in
/// every panel.
pub fn group_series<'a>(
    rows: &'a [SummaryRow],
    ids: Vec<SeriesId>,
    same_x: &dyn Fn(&SummaryRow, &SummaryRow) -> bool,
    x: &dyn Fn(&SummaryRow) -> f64,
) -> Vec<Grouped<'a>> {
    let mut groups: Vec<(SeriesId, Vec<&SummaryRow>)> = Vec::new();
    for (r, id) in rows.iter().zip(ids) {
        let k = match groups.iter().position(|(g, _)| *g == id) {
            Some(k) => k,
            None => {
                groups.push((id, Vec::new()));
                groups.len() - 1
            }
        };
        let entry = &mut groups[k].1;
        if !entry.iter().any(|e| same_x(e, r)) {
            entry.push(r);
        }
    }
    let mut facets: Vec<String> = Vec::new();
    for (id, _) in &groups {
        if !facets.contains(&id.facet) {
            facets.push(id.facet.clone());
        }
    }
    let facet_of = |id: &SeriesId| facets.iter().position(|f| *f == id.facet);
    // Stable sort: ties keep first appearance.
    groups.sort_by_key(|(id, _)| (facet_of(id), estimator_rank(&id.estimator)));
    let mut variants: Vec<&str> = Vec::new();
    for (id, _) in &groups {
        if !is_baseline(&id.estimator) && !variants.contains(&id.variant.as_str()) {
            variants.push(&id.variant);
        }
    }
    let slots = variant_slots(&variants);
    let rank = |v: &str| {
        variants
            .iter()
            .position(|w| *w == v)
            .map_or(0, |k| slots[k])
    };
    let styles: Vec<SeriesStyle> = groups
        .iter()
        .map(|(id, _)| SeriesStyle::of(&id.estimator, rank(&id.variant)))
        .collect();
    groups
        .into_iter()
        .zip(styles)
        .map(|((id, mut rows), style)| {
            rows.sort_by(|a, b| x(a).total_cmp(&x(b)));
            Grouped { id, style, rows }
        })
        .collect()
}

/// The colour slot a variant asks for, by its first setting, so the settings docs/paper.md's
/// figures share look alike in all of them: κ = 1 (the paper's) is GBP's own colour, as is
/// the plain (non-robust) factor; κ = 450 and learned κ come next.
fn preferred_slot(variant: &str) -> Option<usize> {
    match variant.split(' ').next()? {
        "κ=1" | "robust=none" => Some(0),
        "κ=450" => Some(1),
        "κ=auto" => Some(2),
        _ => None,
    }
}

/// A colour slot per variant (in `variants` order): its preferred slot when no earlier
/// variant took it, else the lowest free one (past the palette, slots repeat).
fn variant_slots(variants: &[&str]) -> Vec<usize> {
    let mut taken: Vec<usize> = Vec::new();
    let mut slots: Vec<Option<usize>> = variants
        .iter()
        .map(|v| {
            let p = preferred_slot(v).filter(|p| !taken.contains(p))?;
            taken.push(p);
            Some(p)
        })
        .collect();
    for s in slots.iter_mut().filter(|s| s.is_none()) {
        let free = (0..).find(|k| !taken.contains(k)).unwrap_or(0);
        taken.push(free);
        *s = Some(free);
    }
    slots.into_iter().map(|s| s.unwrap_or(0)).collect()
}

/// Median, first and third quartile of one metric of a row, when all are known.
pub type Quartiles = dyn Fn(&SummaryRow) -> Option<(f64, f64, f64)>;

/// One metric of a figure: a panel per facet part.
pub struct Metric<'m> {
    pub title: &'m str,
    pub y_label: &'m str,
    /// Median, first and third quartile, when all are known.
    pub get: &'m Quartiles,
    /// Leave the exact solve out (it has no consensus time).
    pub skip_exact: bool,
}

/// The panels: for each facet part (six series at most), one per metric in order, titled
/// "facet · metric"; the parts of a split facet share each metric's y range.
pub fn faceted_panels(
    groups: &[Grouped],
    metrics: &[Metric],
    x: &dyn Fn(&SummaryRow) -> f64,
) -> Vec<Panel> {
    let facets: Vec<String> = groups.iter().map(|g| g.id.facet.clone()).collect();
    let mut panels = Vec::new();
    for part in split_facets(&facets) {
        for (m, metric) in metrics.iter().enumerate() {
            let series = part
                .members
                .iter()
                .map(|&k| &groups[k])
                .filter(|g| !(metric.skip_exact && g.id.estimator == "exact"))
                .map(|g| Series {
                    name: g.id.label(),
                    style: g.style,
                    points: g
                        .rows
                        .iter()
                        .filter_map(|r| (metric.get)(r).map(|(md, a, b)| (x(r), md, a, b)))
                        .collect(),
                })
                .collect();
            panels.push(Panel {
                title: format!("{} · {}", part.title(), metric.title),
                y_label: metric.y_label.into(),
                series,
                y_group: Some(format!("{}\u{1f}{m}", part.facet)),
            });
        }
    }
    panels
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::figures::facet::MAX_SERIES_PER_PANEL;
    use crate::figures::style::{Marker, check_panel};

    /// A summary row of `patrol` × `est` at κ `kappa` and mis-ordering `m`.
    pub(crate) fn row(patrol: &str, est: &str, kappa: &str, m: f64) -> SummaryRow {
        SummaryRow {
            map: "cumberland".into(),
            patrol: patrol.into(),
            estimator: est.into(),
            agents: 8,
            kappa: kappa.into(),
            robust: "none".into(),
            gbp_iterations: "3".into(),
            precision: "inverse-variance".into(),
            epsilon: 0.01,
            misorder: Some(m),
            sigma: m,
            loss: 0.0,
            range_m: None,
            pose_sigma_m: 0.0,
            attribution: "naive".into(),
            scenario: String::new(),
            runs: 20,
            censored: 0,
            consensus_median: Some(10.0 + m),
            consensus_q1: Some(9.0),
            consensus_q3: Some(12.0 + m),
            mse_median: Some(m),
            mse_q1: Some(0.5 * m),
            mse_q3: Some(2.0 * m),
            spearman_median: Some(1.0 - m),
            spearman_q1: Some(0.9 - m),
            spearman_q3: Some(1.0),
            kendall_median: None,
            topk_median: None,
            fusion: "replica".into(),
            bytes_per_robot_step_median: None,
            peak_state_bytes_median: None,
            max_abs_error_vs_centralised_median: None,
            kendall_vs_centralised_mean_median: None,
            kendall_vs_centralised_min_median: None,
        }
    }

    /// Rows as the summary orders them (estimator names alphabetical, κ within).
    pub(crate) fn rows(kappas: &[&str]) -> Vec<SummaryRow> {
        let mut out = Vec::new();
        for p in ["cgg", "sebs"] {
            for e in ["exact", "gbp", "simple", "weighted"] {
                for k in kappas {
                    for m in [0.0, 0.2, 0.4] {
                        out.push(row(p, e, k, m));
                    }
                }
            }
        }
        out
    }

    fn grouped(rows: &[SummaryRow]) -> Vec<Grouped<'_>> {
        let x = |r: &SummaryRow| r.misorder.unwrap_or(r.sigma);
        group_series(
            rows,
            series_ids(rows, XVar::Noise),
            &|a, b| x(a) == x(b),
            &x,
        )
    }

    #[test]
    fn series_are_patrol_facets_of_estimators_and_variants() {
        let rows = rows(&["1", "450"]);
        let g = grouped(&rows);
        let labels: Vec<(String, String)> = g
            .iter()
            .map(|g| (g.id.facet.clone(), g.id.label()))
            .collect();
        let want = |f: &str| {
            [
                "simple",
                "weighted",
                "gbp κ=1",
                "gbp κ=450",
                "exact κ=1",
                "exact κ=450",
            ]
            .map(|l| (f.to_owned(), l.to_owned()))
        };
        assert_eq!(labels[..6], want("CGG"));
        assert_eq!(labels[6..], want("SEBS"));
        // The baselines, repeated over κ, are one series of one point per x.
        assert_eq!(g[0].rows.len(), 3);
        // One variant, one colour, for both solvers and in both facets; the solver is the
        // marker.
        assert_eq!(g[2].style.colour, g[4].style.colour);
        assert_eq!(g[2].style.marker, Marker::Triangle);
        assert_eq!(g[4].style.marker, Marker::Diamond);
        assert_eq!(g[3].style, g[9].style);
        assert_ne!(g[2].style.colour, g[3].style.colour);
    }

    #[test]
    fn panels_hold_at_most_six_distinct_series_and_every_series_once() {
        // Five κ: 2 baselines + 5 GBP + 5 exact = 12 series per patrol.
        let rows = rows(&["auto", "1", "100", "450", "2000"]);
        let g = grouped(&rows);
        let metric = Metric {
            title: "MSE",
            y_label: "Σ",
            get: &|r| Some((r.mse_median?, r.mse_q1?, r.mse_q3?)),
            skip_exact: false,
        };
        let x = |r: &SummaryRow| r.misorder.unwrap_or(r.sigma);
        let panels = faceted_panels(&g, &[metric], &x);
        assert_eq!(panels.len(), 4, "two parts per patrol");
        let mut seen = Vec::new();
        for p in &panels {
            assert!(p.series.len() <= MAX_SERIES_PER_PANEL);
            let named: Vec<(&str, SeriesStyle)> = p
                .series
                .iter()
                .map(|s| (s.name.as_str(), s.style))
                .collect();
            assert_eq!(check_panel(&p.title, &named), Ok(()));
            let facet = p.title.split(" (").next().unwrap_or_default().to_owned();
            seen.extend(p.series.iter().map(|s| (facet.clone(), s.name.clone())));
        }
        assert_eq!(seen.len(), 24);
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 24, "a series in two panels");
        assert_eq!(panels[0].title, "CGG (1/2) · MSE");
        assert_eq!(panels[0].y_group, panels[1].y_group);
        assert_ne!(panels[0].y_group, panels[2].y_group);
    }

    #[test]
    fn shared_settings_keep_their_colour_slot_across_figures() {
        assert_eq!(variant_slots(&["κ=1", "κ=450"]), [0, 1]);
        assert_eq!(variant_slots(&["κ=auto", "κ=1", "κ=450"]), [2, 0, 1]);
        assert_eq!(
            variant_slots(&["κ=auto", "κ=1", "κ=100", "κ=450", "κ=2000"]),
            [2, 0, 3, 1, 4]
        );
        // Two variants asking for one slot: the second takes the lowest free one.
        assert_eq!(
            variant_slots(&["κ=1 p=1", "κ=450 p=1", "κ=1 p=1/σ²", "κ=450 p=1/σ²"]),
            [0, 1, 2, 3]
        );
        assert_eq!(
            variant_slots(&["robust=dcs", "robust=huber", "robust=none"]),
            [1, 2, 0]
        );
        assert_eq!(variant_slots(&["naive", "pose-aware"]), [0, 1]);
        assert_eq!(variant_slots(&[""]), [0]);
    }
}
