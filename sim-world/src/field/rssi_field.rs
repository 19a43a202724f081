//! A simulated received-signal-strength field from one static 2.4 GHz transmitter
//! (docs/hardware.md): the paper's hardware setup, one XBee beacon at +5 dBm in a lobby.
//!
//! For a receiver at p and time t:
//!
//! ```text
//! RSSI(p, t) = P0 - 10 n log10(max(d, d0) / d0)   mean path loss (log-distance)
//!            + S(p)                                shadowing: static, spatially correlated
//!            + F(p)                                Rician fast fading, coherent over ~λ/2
//!            + W(t)                                slow temporal wobble (people moving about)
//!            + ε                                   receiver error
//! then rounded to an integer dBm, and lost (no sample) below the sensitivity (-100 dBm).
//! ```
//!
//! * **Ground truth** ([`SignalField::true_value`], [`RssiField::mean_dbm`]) is the noiseless
//!   mean field: path loss + shadowing. Fading, wobble and receiver error are what the robots'
//!   measurements add on top. (The mean of Rician fading in dB is slightly negative, about
//!   -0.3 dB at K = 6 dB; it shifts every node alike and does not change a ranking.)
//! * **Shadowing** is a zero-mean Gaussian field with std `shadowing_sigma_db` sampled on a
//!   regular grid (`grid_step_m`) and interpolated bilinearly. It uses the *separable*
//!   approximation of the exponential (Gudmundson) covariance,
//!   `exp(-|dx|/d_c) · exp(-|dy|/d_c)`, generated exactly on the grid by first-order
//!   autoregressive filtering along rows and then along columns (stationary start, so every
//!   grid value has variance σ²). Along the axes it equals the exponential model; on diagonals
//!   it decorrelates a little faster (L1 instead of L2 distance).
//! * **Fast fading** per robot: a unit-power complex Gaussian `g` evolves as an AR(1) in the
//!   distance moved, `ρ = exp(-moved / coherence_m)`, and `h = sqrt(K/(K+1)) + sqrt(1/(K+1)) g`
//!   gives `F = 10 log10 |h|²` (mean power 1). A parked rover keeps its fading value (ρ = 1),
//!   so its samples vary only by the wobble (an AR(1) in time, std `wobble_sigma_db`, time
//!   constant `wobble_tau_s`) and the receiver error (iid Gaussian, `receiver_sigma_db`).
//! * Walls (the optional multi-wall term of the model) are not implemented.
//!
//! **Randomness.** The transmitter position (two uniforms, always drawn, so the shadowing is the
//! same whether the position is given or drawn) and then the shadowing grid (row-major) come
//! from `Stream::RssiField` of the run seed; each robot's receiver draws from its own
//! `Stream::RssiReceiver { agent }`, exactly four standard normals per sample whatever the
//! parameters, so changing the team size or a noise level never shifts another stream.

use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use swarmrank_agent::map::{NodeId, PatrolGraph};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};
use thiserror::Error;

use super::signal_field::{SignalField, Units};

/// Where the transmitter stands.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TxPosition {
    /// A fixed point in metres, map frame.
    At { x: f64, y: f64 },
    /// Uniform over the bounding box of the patrol nodes.
    #[default]
    UniformInBounds,
}

/// Parameters of an [`RssiField`]; defaults and ranges: docs/hardware.md.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RssiFieldParams {
    pub tx: TxPosition,
    /// Level at the reference distance, dBm (+5 dBm transmitter, free space at 1 m: -35).
    pub p0_dbm: f64,
    /// Path-loss exponent n (lobby, mostly line of sight: 2.5; range 2.0-3.0).
    pub path_loss_exponent: f64,
    /// Reference distance d0, m.
    pub d0_m: f64,
    /// Shadowing std σ_s, dB (4-8).
    pub shadowing_sigma_db: f64,
    /// Shadowing decorrelation distance d_c, m (1-3).
    pub decorrelation_m: f64,
    /// Shadowing grid spacing, m (0.1-0.25).
    pub grid_step_m: f64,
    /// How far the shadowing grid extends beyond the nodes and the map image, m; further out
    /// the edge values are held.
    pub grid_margin_m: f64,
    /// Rician K factor in dB; `None` disables fast fading. (Rayleigh is K = -inf dB, i.e. a
    /// very negative value such as -100.)
    pub rician_k_db: Option<f64>,
    /// Distance over which fading decorrelates, m (about λ/2 = 6 cm at 2.44 GHz).
    pub coherence_m: f64,
    /// Std of the slow temporal wobble, dB (1-2).
    pub wobble_sigma_db: f64,
    /// Time constant of the wobble, s.
    pub wobble_tau_s: f64,
    /// Std of the receiver error, dB. Digi quotes about ±2 dB; read as a 2σ band.
    pub receiver_sigma_db: f64,
    /// Samples below this are lost, dBm.
    pub sensitivity_dbm: f64,
}

impl Default for RssiFieldParams {
    fn default() -> Self {
        RssiFieldParams {
            tx: TxPosition::UniformInBounds,
            p0_dbm: -35.0,
            path_loss_exponent: 2.5,
            d0_m: 1.0,
            shadowing_sigma_db: 6.0,
            decorrelation_m: 2.0,
            grid_step_m: 0.2,
            grid_margin_m: 2.0,
            rician_k_db: Some(6.0),
            coherence_m: 0.06,
            wobble_sigma_db: 1.5,
            wobble_tau_s: 2.0,
            receiver_sigma_db: 1.0,
            sensitivity_dbm: -100.0,
        }
    }
}

/// A parameter that cannot build a field, named as in [`RssiFieldParams`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RssiFieldError {
    #[error("rssi field parameter `{name}` = {value} is invalid: {why}")]
    BadParam {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("the patrol graph has no nodes")]
    EmptyGraph,
    #[error("the shadowing grid would have {0} points; raise grid_step_m")]
    GridTooLarge(usize),
}

const MAX_GRID_POINTS: usize = 20_000_000;

impl RssiFieldParams {
    /// Checks every parameter; the error names the first bad one.
    pub fn validate(&self) -> Result<(), RssiFieldError> {
        let bad = |name, value, why| Err(RssiFieldError::BadParam { name, value, why });
        let finite = [
            ("p0_dbm", self.p0_dbm),
            ("path_loss_exponent", self.path_loss_exponent),
            ("sensitivity_dbm", self.sensitivity_dbm),
        ];
        for (n, v) in finite {
            if !v.is_finite() {
                return bad(n, v, "must be finite");
            }
        }
        let positive = [
            ("d0_m", self.d0_m),
            ("decorrelation_m", self.decorrelation_m),
            ("grid_step_m", self.grid_step_m),
            ("coherence_m", self.coherence_m),
            ("wobble_tau_s", self.wobble_tau_s),
        ];
        for (n, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(n, v, "must be finite and > 0");
            }
        }
        let non_negative = [
            ("shadowing_sigma_db", self.shadowing_sigma_db),
            ("grid_margin_m", self.grid_margin_m),
            ("wobble_sigma_db", self.wobble_sigma_db),
            ("receiver_sigma_db", self.receiver_sigma_db),
        ];
        for (n, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(n, v, "must be finite and >= 0");
            }
        }
        if let Some(k) = self.rician_k_db
            && k.is_nan()
        {
            return bad("rician_k_db", k, "must not be NaN");
        }
        if let TxPosition::At { x, y } = self.tx
            && !(x.is_finite() && y.is_finite())
        {
            return bad("tx", if x.is_finite() { y } else { x }, "must be finite");
        }
        Ok(())
    }
}

/// The static shadowing grid.
#[derive(Debug, Clone, PartialEq)]
struct Grid {
    x0: f64,
    y0: f64,
    step: f64,
    nx: usize,
    ny: usize,
    /// Row-major, `values[iy * nx + ix]`, in dB.
    values: Vec<f64>,
}

impl Grid {
    fn at(&self, ix: usize, iy: usize) -> f64 {
        self.values[iy * self.nx + ix]
    }

    /// Bilinear interpolation; outside the grid the edge values are held.
    fn interpolate(&self, x: f64, y: f64) -> f64 {
        let fx = ((x - self.x0) / self.step).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.y0) / self.step).clamp(0.0, (self.ny - 1) as f64);
        if !(fx.is_finite() && fy.is_finite()) {
            return 0.0;
        }
        let ix = (fx.floor() as usize).min(self.nx.saturating_sub(2));
        let iy = (fy.floor() as usize).min(self.ny.saturating_sub(2));
        let (tx, ty) = (fx - ix as f64, fy - iy as f64);
        let ix1 = (ix + 1).min(self.nx - 1);
        let iy1 = (iy + 1).min(self.ny - 1);
        let a = self.at(ix, iy) * (1.0 - tx) + self.at(ix1, iy) * tx;
        let b = self.at(ix, iy1) * (1.0 - tx) + self.at(ix1, iy1) * tx;
        a * (1.0 - ty) + b * ty
    }
}

/// The simulated RSSI field of one transmitter.
#[derive(Debug, Clone, PartialEq)]
pub struct RssiField {
    params: RssiFieldParams,
    tx: (f64, f64),
    grid: Grid,
    /// Mean RSSI at each node, dBm.
    truth: Vec<f64>,
    node_xy: Vec<(f64, f64)>,
}

fn normal(rng: &mut SimRng) -> f64 {
    StandardNormal.sample(rng)
}

impl RssiField {
    /// Builds the field for `graph` from the run seed (module header: draw order).
    pub fn new(
        graph: &PatrolGraph,
        params: &RssiFieldParams,
        seed: u64,
    ) -> Result<Self, RssiFieldError> {
        params.validate()?;
        if graph.node_count() == 0 {
            return Err(RssiFieldError::EmptyGraph);
        }
        let mut rng = rng_for(seed, Stream::RssiField);
        let nodes = graph.nodes();
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in nodes {
            x0 = x0.min(p.x);
            x1 = x1.max(p.x);
            y0 = y0.min(p.y);
            y1 = y1.max(p.y);
        }
        let (ux, uy): (f64, f64) = (rng.random(), rng.random());
        let tx = match params.tx {
            TxPosition::At { x, y } => (x, y),
            TxPosition::UniformInBounds => (x0 + (x1 - x0) * ux, y0 + (y1 - y0) * uy),
        };

        // Grid over the nodes, the map image and the transmitter, plus the margin.
        let f = graph.frame();
        let (mut gx0, mut gx1, mut gy0, mut gy1) =
            (x0.min(tx.0), x1.max(tx.0), y0.min(tx.1), y1.max(tx.1));
        let (iw, ih) = (
            f64::from(f.image_width_px) * f.resolution,
            f64::from(f.image_height_px) * f.resolution,
        );
        if iw.is_finite() && ih.is_finite() && iw > 0.0 && ih > 0.0 {
            gx0 = gx0.min(f.offset_x);
            gy0 = gy0.min(f.offset_y);
            gx1 = gx1.max(f.offset_x + iw);
            gy1 = gy1.max(f.offset_y + ih);
        }
        let m = params.grid_margin_m;
        let (gx0, gy0, gx1, gy1) = (gx0 - m, gy0 - m, gx1 + m, gy1 + m);
        let step = params.grid_step_m;
        let count = |span: f64| ((span / step).ceil() as usize).saturating_add(1).max(2);
        let (nx, ny) = (count(gx1 - gx0), count(gy1 - gy0));
        let n = nx.saturating_mul(ny);
        if n > MAX_GRID_POINTS {
            return Err(RssiFieldError::GridTooLarge(n));
        }
        let mut v: Vec<f64> = (0..n).map(|_| normal(&mut rng)).collect();
        let rho = (-step / params.decorrelation_m).exp();
        let innov = (1.0 - rho * rho).sqrt();
        for iy in 0..ny {
            for ix in 1..nx {
                let k = iy * nx + ix;
                v[k] = rho * v[k - 1] + innov * v[k];
            }
        }
        for iy in 1..ny {
            for ix in 0..nx {
                let k = iy * nx + ix;
                v[k] = rho * v[k - nx] + innov * v[k];
            }
        }
        let sigma = params.shadowing_sigma_db;
        v.iter_mut().for_each(|x| *x *= sigma);
        let grid = Grid {
            x0: gx0,
            y0: gy0,
            step,
            nx,
            ny,
            values: v,
        };
        let mut field = RssiField {
            params: *params,
            tx,
            grid,
            truth: Vec::new(),
            node_xy: nodes.iter().map(|p| (p.x, p.y)).collect(),
        };
        field.truth = field
            .node_xy
            .iter()
            .map(|&(x, y)| field.mean_dbm(x, y))
            .collect();
        Ok(field)
    }

    pub fn params(&self) -> &RssiFieldParams {
        &self.params
    }

    /// Transmitter position, m.
    pub fn tx(&self) -> (f64, f64) {
        self.tx
    }

    /// Mean path loss only: `P0 - 10 n log10(max(d, d0) / d0)`, dBm.
    pub fn path_loss_dbm(&self, x: f64, y: f64) -> f64 {
        let p = &self.params;
        let d = (x - self.tx.0).hypot(y - self.tx.1).max(p.d0_m);
        p.p0_dbm - 10.0 * p.path_loss_exponent * (d / p.d0_m).log10()
    }

    /// Shadowing at (x, y), dB.
    pub fn shadowing_db(&self, x: f64, y: f64) -> f64 {
        self.grid.interpolate(x, y)
    }

    /// The noiseless mean field at any point: path loss + shadowing, dBm. Ground truth.
    pub fn mean_dbm(&self, x: f64, y: f64) -> f64 {
        self.path_loss_dbm(x, y) + self.shadowing_db(x, y)
    }

    /// Mean RSSI per node id, dBm.
    pub fn values(&self) -> &[f64] {
        &self.truth
    }

    /// A receiver (fading, wobble and noise state) for robot `agent`, on its own stream.
    pub fn receiver(&self, seed: u64, agent: u32) -> RssiReceiver {
        RssiReceiver::new(seed, agent)
    }
}

impl SignalField for RssiField {
    fn true_value(&self, node: NodeId) -> f64 {
        self.truth[node]
    }
    fn node_count(&self) -> usize {
        self.truth.len()
    }
    fn units(&self) -> Units {
        Units::Dbm
    }
    fn ground_truth(&self) -> Vec<f64> {
        self.truth.clone()
    }
}

/// One robot's radio: the time- and trajectory-dependent part of the model.
#[derive(Debug, Clone)]
pub struct RssiReceiver {
    rng: SimRng,
    g: (f64, f64),
    last_pos: Option<(f64, f64)>,
    wobble: f64,
    last_t: Option<f64>,
}

impl RssiReceiver {
    pub fn new(seed: u64, agent: u32) -> Self {
        RssiReceiver {
            rng: rng_for(seed, Stream::RssiReceiver { agent }),
            g: (0.0, 0.0),
            last_pos: None,
            wobble: 0.0,
            last_t: None,
        }
    }

    /// The received level before quantisation and the sensitivity cut, dBm, at (x, y) and
    /// time `t_s` (seconds, non-decreasing). Draws exactly four standard normals.
    pub fn sample_db(&mut self, field: &RssiField, x: f64, y: f64, t_s: f64) -> f64 {
        let p = &field.params;
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let (z_re, z_im, z_w, z_e) = (
            normal(&mut self.rng) * h,
            normal(&mut self.rng) * h,
            normal(&mut self.rng),
            normal(&mut self.rng),
        );
        // Fading: AR(1) on g in the distance moved.
        let rho = match self.last_pos {
            None => 0.0,
            Some((lx, ly)) => {
                let moved = (x - lx).hypot(y - ly);
                if moved.is_finite() {
                    (-moved / p.coherence_m).exp()
                } else {
                    0.0
                }
            }
        };
        let s = (1.0 - rho * rho).max(0.0).sqrt();
        self.g = (rho * self.g.0 + s * z_re, rho * self.g.1 + s * z_im);
        self.last_pos = Some((x, y));
        let fading = match p.rician_k_db {
            None => 0.0,
            Some(k_db) => {
                let k = 10f64.powf(k_db / 10.0);
                let (a, b) = ((k / (k + 1.0)).sqrt(), (1.0 / (k + 1.0)).sqrt());
                let power = (a + b * self.g.0).powi(2) + (b * self.g.1).powi(2);
                10.0 * power.max(1e-6).log10()
            }
        };
        // Wobble: AR(1) in time.
        let a = match self.last_t {
            None => 0.0,
            Some(lt) => (-(t_s - lt).max(0.0) / p.wobble_tau_s).exp(),
        };
        let a = if a.is_finite() { a } else { 0.0 };
        self.wobble = a * self.wobble + (1.0 - a * a).max(0.0).sqrt() * p.wobble_sigma_db * z_w;
        self.last_t = Some(t_s);
        field.mean_dbm(x, y) + fading + self.wobble + p.receiver_sigma_db * z_e
    }

    /// One reading as the XBee reports it: whole dBm, `None` below the sensitivity.
    pub fn sample(&mut self, field: &RssiField, x: f64, y: f64, t_s: f64) -> Option<i32> {
        let v = self.sample_db(field, x, y, t_s).round();
        if v.is_finite() && v >= field.params.sensitivity_dbm {
            Some(v as i32)
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::true_ranking;
    use swarmrank_agent::map::{MapFrame, Node, embedded};

    fn lobby() -> PatrolGraph {
        embedded::load("lobby").unwrap().graph
    }

    fn square(side: f64) -> PatrolGraph {
        let frame = MapFrame {
            image_width_px: 0,
            image_height_px: 0,
            resolution: 0.05,
            offset_x: 0.0,
            offset_y: 0.0,
        };
        let nodes = [(0.0, 0.0), (side, 0.0), (0.0, side), (side, side)]
            .iter()
            .enumerate()
            .map(|(id, &(x, y))| Node { id, x, y })
            .collect();
        PatrolGraph::new("square", frame, nodes, Vec::new())
    }

    fn quiet() -> RssiFieldParams {
        RssiFieldParams {
            tx: TxPosition::At { x: 0.0, y: 0.0 },
            shadowing_sigma_db: 0.0,
            rician_k_db: None,
            wobble_sigma_db: 0.0,
            receiver_sigma_db: 0.0,
            ..RssiFieldParams::default()
        }
    }

    #[test]
    fn rssi_mean_path_loss_matches_the_reference_table() {
        let g = square(30.0);
        let f = RssiField::new(&g, &quiet(), 1).unwrap();
        let at = |d: f64| f.mean_dbm(d, 0.0);
        assert!((at(1.0) - -35.0).abs() < 1e-9);
        assert!((at(0.2) - -35.0).abs() < 1e-9, "inside d0 the level is P0");
        assert!((at(5.0) - -52.47).abs() < 0.01);
        assert!((at(12.2) - -62.16).abs() < 0.01);
        assert!((at(24.4) - -69.69).abs() < 0.01);
        let p3 = RssiFieldParams {
            path_loss_exponent: 3.0,
            ..quiet()
        };
        let f3 = RssiField::new(&g, &p3, 1).unwrap();
        assert!((f3.mean_dbm(24.4, 0.0) - -76.62).abs() < 0.01);
        // no noise at all: samples are the rounded mean
        let mut r = f.receiver(1, 0);
        assert_eq!(r.sample(&f, 5.0, 0.0, 0.0), Some(-52));
    }

    #[test]
    fn rssi_field_is_seeded_and_streams_are_separate() {
        let g = lobby();
        let p = RssiFieldParams::default();
        let a = RssiField::new(&g, &p, 7).unwrap();
        let b = RssiField::new(&g, &p, 7).unwrap();
        let c = RssiField::new(&g, &p, 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.values(), c.values());
        let mut ra = a.receiver(7, 0);
        let mut rb = b.receiver(7, 0);
        let mut r1 = a.receiver(7, 1);
        let sa: Vec<_> = (0..20)
            .map(|i| ra.sample(&a, 3.0, 4.0 + 0.02 * i as f64, i as f64 * 0.05))
            .collect();
        let sb: Vec<_> = (0..20)
            .map(|i| rb.sample(&b, 3.0, 4.0 + 0.02 * i as f64, i as f64 * 0.05))
            .collect();
        let s1: Vec<_> = (0..20)
            .map(|i| r1.sample(&a, 3.0, 4.0 + 0.02 * i as f64, i as f64 * 0.05))
            .collect();
        assert_eq!(sa, sb);
        assert_ne!(sa, s1);
        // The shadowing does not depend on whether the transmitter position is drawn or given.
        let given = RssiFieldParams {
            tx: TxPosition::At { x: 1.0, y: 1.0 },
            ..p
        };
        let d = RssiField::new(&g, &given, 7).unwrap();
        assert_eq!(d.shadowing_db(5.3, 6.1), a.shadowing_db(5.3, 6.1));
        assert_eq!(d.tx(), (1.0, 1.0));
    }

    #[test]
    fn rssi_signal_field_on_the_lobby() {
        let g = lobby();
        let f = RssiField::new(&g, &RssiFieldParams::default(), 3).unwrap();
        let sf: &dyn SignalField = &f;
        assert_eq!(sf.node_count(), 14);
        assert_eq!(sf.units(), Units::Dbm);
        for n in g.nodes() {
            assert_eq!(sf.true_value(n.id), f.mean_dbm(n.x, n.y));
            assert!((-100.0..=-10.0).contains(&sf.true_value(n.id)));
        }
        assert_eq!(true_ranking(sf).len(), 14);
        let (tx, ty) = f.tx();
        let (xs, ys): (Vec<f64>, Vec<f64>) = g.nodes().iter().map(|n| (n.x, n.y)).unzip();
        let within = |v: f64, s: &[f64]| {
            s.iter().cloned().fold(f64::MAX, f64::min) <= v
                && v <= s.iter().cloned().fold(f64::MIN, f64::max)
        };
        assert!(within(tx, &xs) && within(ty, &ys));
    }

    #[test]
    fn rssi_shadowing_has_the_requested_std_and_correlation() {
        let g = square(60.0);
        let p = RssiFieldParams {
            tx: TxPosition::At { x: 0.0, y: 0.0 },
            ..RssiFieldParams::default()
        };
        let f = RssiField::new(&g, &p, 11).unwrap();
        let gr = &f.grid;
        let n = gr.values.len() as f64;
        let mean = gr.values.iter().sum::<f64>() / n;
        let var = gr.values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        assert!((var.sqrt() - 6.0).abs() < 0.6, "std {}", var.sqrt());
        let corr = |lag: usize| {
            let mut s = 0.0;
            let mut c = 0usize;
            for iy in 0..gr.ny {
                for ix in 0..gr.nx - lag {
                    s += (gr.at(ix, iy) - mean) * (gr.at(ix + lag, iy) - mean);
                    c += 1;
                }
            }
            s / c as f64 / var
        };
        // exp(-0.2 / 2) = 0.905, exp(-2 / 2) = 0.368, exp(-6 / 2) = 0.05
        assert!((corr(1) - 0.905).abs() < 0.03, "lag 0.2 m: {}", corr(1));
        assert!((corr(10) - 0.368).abs() < 0.08, "lag 2 m: {}", corr(10));
        assert!(corr(30).abs() < 0.15, "lag 6 m: {}", corr(30));
    }

    #[test]
    fn rssi_fading_has_unit_mean_power_and_parked_samples_only_wobble() {
        let g = square(20.0);
        let p = RssiFieldParams {
            shadowing_sigma_db: 0.0,
            wobble_sigma_db: 0.0,
            receiver_sigma_db: 0.0,
            ..quiet()
        };
        let p = RssiFieldParams {
            rician_k_db: Some(6.0),
            ..p
        };
        let f = RssiField::new(&g, &p, 5).unwrap();
        let mut r = f.receiver(5, 0);
        let n = 20_000;
        let mut power = 0.0;
        for i in 0..n {
            let x = 3.0 + 0.5 * i as f64 % 10.0; // moves 0.5 m per sample: independent draws
            let v = r.sample_db(&f, x, 4.0, i as f64);
            power += 10f64.powf((v - f.mean_dbm(x, 4.0)) / 10.0);
        }
        assert!(
            (power / n as f64 - 1.0).abs() < 0.03,
            "{}",
            power / n as f64
        );

        // Parked: fading frozen, only wobble + receiver error.
        let p = RssiFieldParams {
            rician_k_db: Some(6.0),
            wobble_sigma_db: 1.5,
            receiver_sigma_db: 1.0,
            ..quiet()
        };
        let f = RssiField::new(&g, &p, 5).unwrap();
        let mut r = f.receiver(5, 2);
        let s: Vec<f64> = (0..4000)
            .map(|i| r.sample_db(&f, 7.0, 3.0, i as f64 * 0.05))
            .collect();
        let m = s.iter().sum::<f64>() / s.len() as f64;
        let sd = (s.iter().map(|v| (v - m).powi(2)).sum::<f64>() / s.len() as f64).sqrt();
        assert!(sd > 1.0 && sd < 2.5, "parked std {sd}");
        // Successive parked samples are strongly correlated (the wobble is slow).
        let d = s.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>() / (s.len() - 1) as f64;
        assert!(d < 2.0, "mean step {d}");
    }

    #[test]
    fn rssi_samples_are_whole_dbm_and_cut_below_sensitivity() {
        let g = square(200.0);
        let p = RssiFieldParams {
            tx: TxPosition::At { x: 0.0, y: 0.0 },
            p0_dbm: -48.0,
            path_loss_exponent: 3.0,
            ..RssiFieldParams::default()
        };
        let f = RssiField::new(&g, &p, 2).unwrap();
        let mut r = f.receiver(2, 0);
        let (mut lost, mut got) = (0, 0);
        for i in 0..2000 {
            let d = 1.0 + i as f64 * 0.1;
            match r.sample(&f, d, 0.0, i as f64 * 0.05) {
                Some(v) => {
                    assert!(v >= -100);
                    got += 1;
                }
                None => lost += 1,
            }
        }
        assert!(lost > 100 && got > 100, "lost {lost}, got {got}");
    }

    /// The validation of docs/hardware.md: fit n and sigma back from a simulated patrol log (least
    /// squares on RSS = A - 10 n log10 d) and check they fall in the plausible ranges
    /// (n 2.0-3.0 give or take the single-room spread, sigma 4-9 dB including fading).
    #[test]
    fn rssi_fit_recovers_path_loss_exponent_and_sigma() {
        let g = lobby();
        let mut fitted = Vec::new();
        for seed in 1u64..=8 {
            let f = RssiField::new(&g, &RssiFieldParams::default(), seed).unwrap();
            let mut r = f.receiver(seed, 0);
            let mut rng = rng_for(seed, Stream::Movement);
            let (mut xs, mut ys) = (Vec::new(), Vec::new());
            for i in 0..3000 {
                let (x, y): (f64, f64) = (rng.random::<f64>() * 20.0, rng.random::<f64>() * 14.0);
                let d = (x - f.tx().0).hypot(y - f.tx().1);
                if d < 1.0 {
                    continue;
                }
                if let Some(v) = r.sample(&f, x, y, i as f64 * 0.05) {
                    xs.push(-10.0 * d.log10());
                    ys.push(f64::from(v));
                }
            }
            let n = xs.len() as f64;
            let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
            let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
            let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
            let slope = sxy / sxx; // = n
            let a = my - slope * mx;
            let resid = xs
                .iter()
                .zip(&ys)
                .map(|(x, y)| (y - a - slope * x).powi(2))
                .sum::<f64>()
                / (n - 2.0);
            let sigma = resid.sqrt();
            eprintln!("seed {seed}: fitted n = {slope:.2}, sigma = {sigma:.2} dB");
            assert!((1.8..=3.2).contains(&slope), "seed {seed}: n = {slope}");
            assert!((4.0..=9.0).contains(&sigma), "seed {seed}: sigma = {sigma}");
            fitted.push(slope);
        }
        // One room with correlated shadowing biases a single fit by a few tenths (the public
        // datasets' per-anchor fits spread as widely); across rooms the fit is unbiased.
        let mean_n = fitted.iter().sum::<f64>() / fitted.len() as f64;
        eprintln!("mean fitted n over {} seeds = {mean_n:.2}", fitted.len());
        assert!((2.2..=2.8).contains(&mean_n), "mean n = {mean_n}");
    }

    #[test]
    fn rssi_bad_params_are_named() {
        let g = lobby();
        let p = RssiFieldParams {
            decorrelation_m: 0.0,
            ..RssiFieldParams::default()
        };
        let e = RssiField::new(&g, &p, 1).unwrap_err();
        assert!(e.to_string().contains("decorrelation_m"), "{e}");
        let p = RssiFieldParams {
            grid_step_m: 1e-4,
            ..RssiFieldParams::default()
        };
        assert!(matches!(
            RssiField::new(&g, &p, 1),
            Err(RssiFieldError::GridTooLarge(_))
        ));
    }
}
