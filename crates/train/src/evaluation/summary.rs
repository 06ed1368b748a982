//! Running totals per sampling method and the report they give.

use nashformer_metrics::coverage::{Coverage, EquilibriumOutcomes, OutcomeRecall};
use nashformer_metrics::womd::{MetricValues, MetricsAccumulator, MetricsReport, MotionMetricsConfig};
use nashformer_sampling::Sampler;
use serde::{Deserialize, Serialize};

/// Mean coverage of the chosen samples over the scenes (paper eq. 18, dataset-averaged).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CoverageMeans {
    /// Distinct equilibrium (LNE) labels among the chosen samples; `None` without a utility model.
    pub n_modes: Option<f64>,
    /// Entropy of the chosen weights over LNE labels; `None` without a utility model.
    pub h_util: Option<f64>,
    /// Entropy over the post-hoc yield labels.
    pub h_yield: f64,
    /// Entropy over the post-hoc follow labels.
    pub h_follow: f64,
    /// Entropy over the post-hoc time-to-collision bins.
    pub h_ttc: f64,
}

/// Mean ground-truth outcome recall over the scenes that have labels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecallMeans {
    /// Covered outcomes / counted outcomes, averaged over scenes.
    pub recall: f64,
    /// Probability of the covered outcomes / probability of the counted ones, averaged.
    pub weighted_recall: f64,
    /// Scenes counted.
    pub n_scenes: usize,
}

/// How the equilibria of each scene's K samples map to its ground-truth outcomes, averaged
/// over the scenes that have labels (with a utility model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EquilibriumMeans {
    /// Mean equilibria per scene.
    pub n_equilibria: f64,
    /// Mean counted outcomes (probability >= 0.05) per scene.
    pub n_outcomes: f64,
    /// Mean share of the equilibria that realise some counted outcome.
    pub precision: f64,
    /// Mean share of the counted outcomes that some equilibrium realises.
    pub recall: f64,
    /// Mean probability share of the realised outcomes.
    pub weighted_recall: f64,
    /// Mean equilibria per realised outcome, over the scenes where some outcome is realised.
    pub duplicates: Option<f64>,
    /// Scenes counted.
    pub n_scenes: usize,
}

/// Running sums of [`EquilibriumMeans`].
#[derive(Debug, Default, Clone, Copy)]
pub struct EquilibriumTotals {
    sums: [f64; 5],
    duplicates: (f64, usize),
    n_scenes: usize,
}

impl EquilibriumTotals {
    /// Adds one scene.
    pub fn add(&mut self, m: &EquilibriumOutcomes) {
        let values =
            [m.n_equilibria as f64, m.n_outcomes as f64, m.precision.into(), m.recall.into(), m.weighted_recall.into()];
        for (sum, v) in self.sums.iter_mut().zip(values) {
            *sum += v;
        }
        if let Some(d) = m.duplicates {
            self.duplicates.0 += f64::from(d);
            self.duplicates.1 += 1;
        }
        self.n_scenes += 1;
    }

    /// The means, if any scene was added.
    pub fn means(&self) -> Option<EquilibriumMeans> {
        let n = self.n_scenes as f64;
        (self.n_scenes > 0).then(|| EquilibriumMeans {
            n_equilibria: self.sums[0] / n,
            n_outcomes: self.sums[1] / n,
            precision: self.sums[2] / n,
            recall: self.sums[3] / n,
            weighted_recall: self.sums[4] / n,
            duplicates: (self.duplicates.1 > 0).then(|| self.duplicates.0 / self.duplicates.1 as f64),
            n_scenes: self.n_scenes,
        })
    }
}

/// Coverage and accuracy when only the first `n_samples` are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Samples chosen.
    pub n_samples: usize,
    /// Mean distinct LNE labels among them; `None` without a utility model.
    pub n_modes: Option<f64>,
    /// Their WOMD minADE (mean over the breakdowns).
    pub min_ade: Option<f32>,
    /// Their WOMD miss rate.
    pub miss_rate: Option<f32>,
}

/// One sampling method's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SamplerReport {
    /// Its name, e.g. `NMS 2.5`.
    pub sampler: String,
    /// WOMD headline metrics of the chosen samples (the mean over the breakdowns).
    pub womd: MetricValues,
    /// The full WOMD breakdown by object type and horizon.
    pub womd_breakdown: MetricsReport,
    /// Coverage of the chosen samples.
    pub coverage: CoverageMeans,
    /// Ground-truth outcome recall, where labels were given.
    pub recall: Option<RecallMeans>,
    /// Coverage and minADE with 1..=S chosen samples.
    pub curve: Vec<CurvePoint>,
}

/// A model's evaluation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Scenes evaluated.
    pub n_scenes: usize,
    /// Mean `KL(q || q*)` of the K samples (the coverage loss), with a utility model.
    pub coverage_kl: Option<f64>,
    /// Mean equilibria per scene Mean Shift finds among the earlier decoder layers' samples.
    pub equilibria: Option<f64>,
    /// How the equilibria of the final layer's K samples (the ones NES and N_modes use) map
    /// to the ground-truth outcomes, with a utility model and the benchmark's labels.
    pub equilibrium_outcomes: Option<EquilibriumMeans>,
    /// The same for the final layer's K samples, each taken as its own equilibrium: the
    /// share of samples that realise an outcome, and the recall any equilibria of them can
    /// reach. With the benchmark's labels (no utility model needed).
    #[serde(default)]
    pub sample_outcomes: Option<EquilibriumMeans>,
    /// With lane snapping, the share of the samples' target paths redrawn along a lane
    /// route (the rest were farther than the tolerance from every route).
    #[serde(default)]
    pub lane_snapped: Option<f64>,
    /// Per sampling method.
    pub samplers: Vec<SamplerReport>,
}

/// Running totals of one sampling method.
pub(super) struct SamplerTotals {
    pub womd: MetricsAccumulator,
    pub curve: Vec<MetricsAccumulator>,
    pub curve_modes: Vec<f64>,
    n_scenes: usize,
    coverage_sum: [f64; 5],
    has_lne: bool,
    recall_sum: [f64; 2],
    n_recall: usize,
}

impl SamplerTotals {
    /// `has_lne`: whether the scenes come with equilibrium labels (N_modes, H_Util).
    pub fn new(cfg: MotionMetricsConfig, n_select: usize, has_lne: bool) -> nashformer_metrics::Result<Self> {
        Ok(Self {
            womd: MetricsAccumulator::new(cfg.clone())?,
            curve: (0..n_select).map(|_| MetricsAccumulator::new(cfg.clone())).collect::<Result<_, _>>()?,
            curve_modes: vec![0.0; n_select],
            n_scenes: 0,
            coverage_sum: [0.0; 5],
            has_lne,
            recall_sum: [0.0; 2],
            n_recall: 0,
        })
    }

    /// Adds one scene's coverage (once per scene).
    pub fn add_coverage(&mut self, c: &Coverage) {
        self.n_scenes += 1;
        for (sum, v) in self.coverage_sum.iter_mut().zip([c.n_modes as f32, c.h_util, c.h_yield, c.h_follow, c.h_ttc]) {
            *sum += f64::from(v);
        }
    }

    pub fn add_recall(&mut self, r: &OutcomeRecall) {
        self.recall_sum[0] += f64::from(r.recall);
        self.recall_sum[1] += f64::from(r.weighted_recall);
        self.n_recall += 1;
    }

    pub fn report(&self, sampler: &Sampler) -> SamplerReport {
        let n = self.n_scenes.max(1) as f64;
        let mean = |i: usize| self.coverage_sum[i] / n;
        let lne = |i: usize| self.has_lne.then(|| mean(i));
        let womd = self.womd.report();
        SamplerReport {
            sampler: sampler.label(),
            womd: womd.mean,
            womd_breakdown: womd,
            coverage: CoverageMeans {
                n_modes: lne(0),
                h_util: lne(1),
                h_yield: mean(2),
                h_follow: mean(3),
                h_ttc: mean(4),
            },
            recall: (self.n_recall > 0).then(|| RecallMeans {
                recall: self.recall_sum[0] / self.n_recall as f64,
                weighted_recall: self.recall_sum[1] / self.n_recall as f64,
                n_scenes: self.n_recall,
            }),
            curve: self
                .curve
                .iter()
                .enumerate()
                .map(|(i, acc)| {
                    let r = acc.report();
                    CurvePoint {
                        n_samples: i + 1,
                        n_modes: self.has_lne.then(|| self.curve_modes[i] / n),
                        min_ade: r.mean.min_ade,
                        miss_rate: r.mean.miss_rate,
                    }
                })
                .collect(),
        }
    }
}

/// A plain-text table of a report, one row per sampling method.
pub fn table(report: &EvalReport) -> String {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let g = |v: Option<f32>| f(v.map(f64::from));
    let mut out = format!(
        "{:<12} {:>7} {:>7} {:>6} {:>6} {:>7} {:>6} {:>6} {:>6} {:>6} {:>6} {:>7}\n",
        "sampling",
        "minADE",
        "minFDE",
        "MR",
        "mAP",
        "N_modes",
        "H_Util",
        "H_Yld",
        "H_Fol",
        "H_TTC",
        "recall",
        "w.recall"
    );
    for s in &report.samplers {
        out += &format!(
            "{:<12} {:>7} {:>7} {:>6} {:>6} {:>7} {:>6} {:>6} {:>6} {:>6} {:>6} {:>7}\n",
            s.sampler,
            g(s.womd.min_ade),
            g(s.womd.min_fde),
            g(s.womd.miss_rate),
            g(s.womd.map),
            f(s.coverage.n_modes),
            f(s.coverage.h_util),
            f(Some(s.coverage.h_yield)),
            f(Some(s.coverage.h_follow)),
            f(Some(s.coverage.h_ttc)),
            f(s.recall.map(|r| r.recall)),
            f(s.recall.map(|r| r.weighted_recall)),
        );
    }
    if let Some(share) = report.lane_snapped {
        out += &format!("lane snapping: {share:.3} of the samples' target paths redrawn along a lane route\n");
    }
    if let Some(kl) = report.coverage_kl {
        out += &format!("coverage KL(q || q*) of the K samples: {kl:.3}\n");
    }
    if let Some(e) = &report.equilibrium_outcomes {
        out += &format!(
            "equilibria of the K samples against the true outcomes ({} scenes): {:.2} equilibria for {:.2} outcomes \
             per scene; precision {:.3}, recall {:.3} (weighted {:.3}), {} equilibria per realised outcome\n",
            e.n_scenes,
            e.n_equilibria,
            e.n_outcomes,
            e.precision,
            e.recall,
            e.weighted_recall,
            f(e.duplicates)
        );
    }
    if let Some(e) = &report.sample_outcomes {
        out += &format!(
            "the K samples themselves against the true outcomes: {:.3} of the samples realise one; {:.3} of the \
             outcomes (weighted {:.3}) are realised by some sample, {} samples per realised outcome\n",
            e.precision,
            e.recall,
            e.weighted_recall,
            f(e.duplicates)
        );
    }
    out
}
