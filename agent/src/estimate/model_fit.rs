//! What a replica learns about its own model: the smoothness scale κ, the measurement-noise
//! scale, robust weights of the rows, and each robot's reliability (docs/model.md §13–§14).
//!
//! * **κ** (`Calibration::Auto`): at each refit, the variogram estimate
//!   ([`super::kappa::variogram_kappa`]) centres a bracket of ×/÷ [`KAPPA_BRACKET`] (the clamp
//!   that keeps sparse data from sending κ to 0 or ∞; the previous κ centres it while the
//!   variogram is undefined), and the type-II ML estimate inside it
//!   ([`super::evidence::ml_kappa`]) becomes the model's κ.
//! * **Noise scale** `s²` (Auto): measurement variances are the configured ones times `s²`,
//!   learned from the within-node scatter of repeat visits — `Σ p (z − z̄)²` over rows is χ²
//!   with `Σ (n − 1)` degrees of freedom when the configured σ is right. This is the
//!   pure-error estimate of σ: it does not depend on κ, so κ is fitted given it. Each robot
//!   gets its own scale `s²_r` (one robot's sensor may be far noisier than the rest), shrunk
//!   with [`NOISE_PRIOR_DOF`] pseudo-degrees toward the team's: the median of the robots'
//!   own ratios, itself shrunk toward 1 with as many pseudo-degrees against all the team's
//!   degrees, so two readings set nothing and one noisy robot does not inflate the others. A
//!   robot's scale never goes below the team's (a stuck sensor shows no scatter at all).
//! * **Robust weights** ([`RobustKernel`]): each row `(r, i)` gets `w_ri` from its residual
//!   against its cavity (the node's belief without that row: GBP's incoming messages plus
//!   the other rows); rows are re-weighted at their node whenever its data change, and all
//!   rows at every refit (IRLS interleaved with the GBP sweeps).
//! * **Reliability** of robot `r`: the precision-weighted mean of its row weights over nodes
//!   where another robot has data too (where it can be contradicted); 1 without such nodes.
//!   It multiplies all of `r`'s rows, so a robot that disagrees consistently is discounted
//!   also where it alone has been.
//!
//! * **Pose inflation** ([`Attribution::PoseAware`], [`super::pose`]): a row whose readings
//!   came with pose variance gets its variance widened by that variance times the field's
//!   squared gradient at the node, estimated from GBP's means at each refit.
//!
//! Refits happen when the replica's measurement count first reaches a threshold that grows
//! geometrically ([`REFIT_MIN_NEW`], [`REFIT_GROWTH`]): O(log M) refits per run, each a few
//! dense solves. Everything is a function of the replica and its history, so replicas fed the
//! same messages learn bit-identical models, and a journal replay rebuilds the same one.
//!
//! With `Calibration::Fixed` and no robust kernel the unaries are the table's totals exactly,
//! so the paper's settings give the numbers they always gave.

use serde::{Deserialize, Serialize};

use super::evidence::ml_kappa;
use super::gbp::GbpState;
use super::kappa::variogram_kappa;
use super::model::{GbpParams, ModelError};
use super::pose::{Attribution, gradient_sq_into, pose_factor};
use super::robust::{RobustKernel, RowTerms, reweight_rows};
use super::stats_table::{Entry, StatsTable};
use crate::map::{NodeId, PatrolGraph};

/// How κ and the noise scale are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Calibration {
    /// κ as configured, variances as configured.
    #[default]
    Fixed,
    /// Both learned from the data; the configured κ is only the starting value.
    Auto,
}

/// The model-fitting choices of one agent.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FitSettings {
    pub calibration: Calibration,
    pub robust: RobustKernel,
    #[serde(default)]
    pub attribution: Attribution,
}

/// κ may move at most this factor either side of the variogram estimate in one refit.
pub const KAPPA_BRACKET: f64 = 100.0;
/// Pseudo-degrees of freedom of the noise scale's prior at 1 (the configured σ).
pub const NOISE_PRIOR_DOF: f64 = 4.0;
/// No refit before the replica holds this many measurements, and at least this many new ones
/// between refits.
pub const REFIT_MIN_NEW: u64 = 4;
/// A refit is due when the replica has grown by this fraction since the last one.
pub const REFIT_GROWTH: f64 = 0.25;

/// The learned part of one replica's model.
#[derive(Debug, Clone)]
pub struct ModelFit {
    settings: FitSettings,
    params: GbpParams,
    /// The team's noise scale (what σ reports).
    noise_scale: f64,
    /// Each robot's own noise scale, by robot id (all `noise_scale` until data say otherwise).
    robot_scale: Vec<f64>,
    /// Robust weight of row `(r, i)` at `r * nodes + i`.
    row_weight: Vec<f64>,
    reliability: Vec<f64>,
    /// `|∇f_i|²` per node as of the last refit (pose-aware attribution; all 0 otherwise).
    grad_sq: Vec<f64>,
    /// Whether any `grad_sq` is non-zero (some row may be inflated).
    inflating: bool,
    nodes: usize,
    next_refit_at: u64,
    refits: u32,
}

impl ModelFit {
    pub fn new(settings: FitSettings, params: GbpParams, robots: usize, nodes: usize) -> Self {
        ModelFit {
            settings,
            params,
            noise_scale: 1.0,
            robot_scale: vec![1.0; robots],
            row_weight: vec![1.0; robots * nodes],
            reliability: vec![1.0; robots],
            grad_sq: vec![0.0; nodes],
            inflating: false,
            nodes,
            next_refit_at: REFIT_MIN_NEW,
            refits: 0,
        }
    }

    /// A model that is never fitted or re-weighed (fusion mode `gbp`, which refuses learning
    /// and kernels): the configured parameters and noise scale 1, with none of the per-row
    /// state [`ModelFit::new`] allocates (R × N weights). Only its parameters, σ and
    /// reliabilities (none reported) are read; the table methods are the replica's.
    pub fn fixed(settings: FitSettings, params: GbpParams) -> Self {
        ModelFit::new(settings, params, 0, 0)
    }

    pub fn settings(&self) -> FitSettings {
        self.settings
    }
    /// The model's current parameters (κ included).
    pub fn params(&self) -> GbpParams {
        self.params
    }
    /// `s²`: learned variances are the configured ones times this (the team's scale).
    pub fn noise_scale(&self) -> f64 {
        self.noise_scale
    }
    /// `s²_r` of every robot, by robot id.
    pub fn robot_noise_scales(&self) -> &[f64] {
        &self.robot_scale
    }
    /// Each robot's reliability in `(0, 1]`, by robot id.
    pub fn reliability(&self) -> &[f64] {
        &self.reliability
    }
    /// The reliabilities worth reporting: empty without a robust kernel (all 1 by design).
    pub fn reported_reliability(&self) -> &[f64] {
        if self.settings.robust.is_none() {
            &[]
        } else {
            &self.reliability
        }
    }
    /// σ of a measurement configured at `precision`, under the learned noise scale.
    pub fn sigma(&self, precision: f64) -> f64 {
        (self.noise_scale / precision).sqrt()
    }
    pub fn refits(&self) -> u32 {
        self.refits
    }

    /// Whether the unaries are the table's plain totals (nothing learned, nothing reweighted,
    /// nothing inflated).
    pub fn is_plain(&self) -> bool {
        self.settings.calibration == Calibration::Fixed
            && self.settings.robust.is_none()
            && !self.inflating
    }

    /// Whether anything is ever learned from `table`: a calibration or kernel, or pose
    /// variances a pose-aware model must account for.
    fn learns(&self, table: &StatsTable) -> bool {
        self.settings.calibration == Calibration::Auto
            || !self.settings.robust.is_none()
            || (self.settings.attribution == Attribution::PoseAware && table.has_pose_variance())
    }

    /// The squared field gradient per node the model uses (all 0 unless pose-aware).
    pub fn gradient_sq(&self) -> &[f64] {
        &self.grad_sq
    }

    /// The pose factor of row `e` at `node` (exactly 1 unless inflating, so the arithmetic
    /// of a model without pose variance is what it always was).
    fn pose_weight(&self, e: &Entry, robot: usize, node: NodeId) -> f64 {
        if self.inflating {
            pose_factor(e, self.grad_sq[node], self.robot_scale[robot])
        } else {
            1.0
        }
    }

    /// Node `node`'s unary factor `(P, S)` under the current model.
    pub fn unary(&self, table: &StatsTable, node: NodeId) -> (f64, f64) {
        if self.is_plain() {
            let t = table.node_totals(node);
            return (t.prec_sum, t.weighted_sum);
        }
        self.unary_with(table, node, |_| None)
    }

    /// [`ModelFit::unary`] with some robots' rows replaced: `replaced(r)` is `Some((P, S))`
    /// for a row another part of the model gives its factor (the joint model's readings,
    /// already under the robot's noise scale and not re-weighed), `None` for a row taken as
    /// this model weighs it. With every row `None` it is the sum `unary` forms, bit for bit.
    pub fn unary_with(
        &self,
        table: &StatsTable,
        node: NodeId,
        replaced: impl Fn(usize) -> Option<(f64, f64)>,
    ) -> (f64, f64) {
        let (mut p, mut s) = (0.0, 0.0);
        for r in 0..table.robots() {
            if let Some((rp, rs)) = replaced(r) {
                p += rp;
                s += rs;
                continue;
            }
            let e = table.entry(r, node);
            let f = self.reliability[r]
                * self.row_weight[r * self.nodes + node]
                * self.pose_weight(e, r, node);
            let scale = self.robot_scale[r];
            p += f * e.prec_sum / scale;
            s += f * e.weighted_sum / scale;
        }
        (p, s)
    }

    /// Every node's unary factor under the current model.
    pub fn unaries(&self, table: &StatsTable) -> Vec<(f64, f64)> {
        (0..table.nodes()).map(|i| self.unary(table, i)).collect()
    }

    /// Re-weights the rows at `node`. Each row is tested against its cavity: what the rest of
    /// the model says about the node without that row — the messages flowing in (`inflow`,
    /// GBP's `(η, Λ)` from the neighbours) plus the other robots' rows at their current
    /// weights. `χ = |z̄_ri − m_cav| / √(1/P_ri + v_cav)`. Testing against the cavity rather
    /// than the full mean keeps a bad row from masking itself (a stuck robot pulls the mean
    /// toward itself), and still judges a robot alone at a node by its neighbours' beliefs.
    /// A cavity without information leaves the row's weight alone.
    pub fn reweight_node(&mut self, table: &StatsTable, node: NodeId, inflow: (f64, f64)) {
        let kernel = self.settings.robust;
        if kernel.is_none() {
            return;
        }
        let stride = self.nodes;
        let rows: Vec<RowTerms> = (0..table.robots())
            .map(|r| {
                let e = table.entry(r, node);
                RowTerms {
                    mean: e.mean(),
                    rel: self.reliability[r],
                    pose: self.pose_weight(e, r, node),
                    scale: self.robot_scale[r],
                    sum: e.weighted_sum,
                    prec: e.prec_sum,
                }
            })
            .collect();
        let mut weights: Vec<f64> = (0..rows.len())
            .map(|r| self.row_weight[r * stride + node])
            .collect();
        reweight_rows(kernel, inflow, &rows, &mut weights);
        for (r, w) in weights.into_iter().enumerate() {
            self.row_weight[r * stride + node] = w;
        }
    }

    /// Whether the replica has grown enough since the last refit.
    pub fn refit_due(&self, table: &StatsTable) -> bool {
        self.learns(table) && total_measurements(table) >= self.next_refit_at
    }

    /// Refits the model to the replica: the noise scale (Auto), every row's weight against
    /// GBP's current messages and the reliabilities, then κ (Auto).
    pub fn refit(
        &mut self,
        graph: &PatrolGraph,
        table: &StatsTable,
        gbp: &GbpState,
    ) -> Result<(), ModelError> {
        let total = total_measurements(table);
        let grown = (total as f64 * (1.0 + REFIT_GROWTH)).ceil() as u64;
        self.next_refit_at = grown.max(total + REFIT_MIN_NEW);
        self.refits += 1;
        let auto = self.settings.calibration == Calibration::Auto;
        if auto {
            self.fit_noise_scales(table);
        }
        if self.settings.attribution == Attribution::PoseAware && table.has_pose_variance() {
            gradient_sq_into(graph, gbp, &mut self.grad_sq);
            self.inflating = self.grad_sq.iter().any(|&g| g > 0.0);
        }
        for i in 0..table.nodes().min(gbp.node_count()) {
            self.reweight_node(table, i, gbp.inflow(i));
        }
        self.update_reliability(table);
        if auto {
            let unaries = self.unaries(table);
            let centre = variogram_kappa(graph, &unaries).map_or(self.params.kappa, |k| k.kappa);
            if let Some(fit) = ml_kappa(
                graph,
                &self.params,
                &unaries,
                centre / KAPPA_BRACKET,
                centre * KAPPA_BRACKET,
            ) {
                let params = GbpParams {
                    kappa: fit.kappa,
                    ..self.params
                };
                params.validate()?;
                self.params = params;
            }
        }
        Ok(())
    }

    /// The team's and every robot's noise scale (see the module header).
    fn fit_noise_scales(&mut self, table: &StatsTable) {
        let (team, robots) = noise_scales(&robot_scatter(table));
        self.noise_scale = team;
        self.robot_scale.copy_from_slice(&robots);
    }

    /// Adopts a model learned elsewhere (fusion mode `gbp`, where the swarm learns κ and the
    /// noise scale by epochs, [`crate::estimate::distributed`]): what κ and σ report.
    pub(crate) fn adopt(&mut self, kappa: f64, noise_scale: f64) {
        self.params.kappa = kappa;
        self.noise_scale = noise_scale;
    }

    fn update_reliability(&mut self, table: &StatsTable) {
        if self.settings.robust.is_none() {
            return;
        }
        let n = table.nodes();
        let shared: Vec<bool> = (0..n)
            .map(|i| {
                (0..table.robots())
                    .filter(|&r| !table.entry(r, i).is_empty())
                    .count()
                    > 1
            })
            .collect();
        for r in 0..table.robots() {
            let (mut wp, mut p) = (0.0, 0.0);
            for (i, _) in shared.iter().enumerate().filter(|(_, s)| **s) {
                let e = table.entry(r, i);
                wp += self.row_weight[r * n + i] * e.prec_sum;
                p += e.prec_sum;
            }
            self.reliability[r] = if p > 0.0 { wp / p } else { 1.0 };
        }
    }
}

/// Measurements the replica holds, all robots.
fn total_measurements(table: &StatsTable) -> u64 {
    table.versions().iter().sum()
}

/// The within-row scatter of every robot: `(Σ p (z − z̄)², Σ (n − 1))` by robot id.
fn robot_scatter(table: &StatsTable) -> Vec<(f64, f64)> {
    (0..table.robots())
        .map(|r| scatter_of(table.row(r)))
        .collect()
}

/// One robot's within-row scatter `(Σ p (z − z̄)², Σ (n − 1))` over its rows `rows`.
pub(crate) fn scatter_of<'a>(rows: impl IntoIterator<Item = &'a Entry>) -> (f64, f64) {
    let (mut ss, mut dof) = (0.0, 0.0);
    for e in rows {
        if let Some(rss) = e.residual_ss() {
            ss += rss;
            dof += f64::from(e.count - 1);
        }
    }
    (ss, dof)
}

/// The team's noise scale and every robot's from each robot's within-row scatter
/// `(Σ p (z − z̄)², Σ (n − 1))`, by robot id (see the module header). Shared by the replica's
/// refit and fusion mode `gbp`'s epochs, which gather the same scatter from every robot.
pub(crate) fn noise_scales(scatter: &[(f64, f64)]) -> (f64, Vec<f64>) {
    let ratios: Vec<f64> = scatter
        .iter()
        .filter(|(_, dof)| *dof > 0.0)
        .map(|(ss, dof)| ss / dof)
        .collect();
    let total_dof: f64 = scatter.iter().map(|(_, dof)| dof).sum();
    let team = if ratios.is_empty() {
        1.0
    } else {
        let med = median(ratios);
        usable(
            (NOISE_PRIOR_DOF + med * total_dof) / (NOISE_PRIOR_DOF + total_dof),
            1.0,
        )
    };
    // Never below the team's: scatter can show that a robot is noisier than the rest, not
    // that it is better — a stuck sensor has none, and would otherwise outweigh the team.
    let robots = scatter
        .iter()
        .map(|&(ss, dof)| {
            let own = (NOISE_PRIOR_DOF * team + ss) / (NOISE_PRIOR_DOF + dof);
            usable(own, team).max(team)
        })
        .collect();
    (team, robots)
}

/// The median of `v` (not empty), the mean of the middle two for an even count.
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A positive finite scale, or `fallback`.
fn usable(s: f64, fallback: f64) -> f64 {
    if s.is_finite() && s > 0.0 {
        s
    } else {
        fallback
    }
}
