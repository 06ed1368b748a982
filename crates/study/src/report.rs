//! `report.md` and `report.json`: the ablation table, the baselines beside the models,
//! the paper's numbers for the same rows, and which of the paper's claims this run supports.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::baselines;
use super::figures::Picture;
use super::{sampler_index, StudyResults, MODELS};
use nashformer_train::evaluation::{EquilibriumMeans, EvalReport, SamplerReport};

/// The report's columns, in order.
pub const COLUMNS: [&str; 13] = [
    "KL",
    "minADE",
    "minFDE",
    "miss rate",
    "mAP",
    "N_modes",
    "H_Util",
    "H_Yield",
    "H_Follow",
    "H_TTC",
    "recall",
    "weighted recall",
    "scenes",
];

/// One row of the ablation table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Whether the predictor trained with the coverage loss (the paper's "GT loss").
    pub gt_loss: bool,
    /// The sampling method.
    pub method: String,
    /// Values in [`COLUMNS`] order (`None`: not measured); with several seeds, the mean.
    pub values: Vec<Option<f64>>,
    /// With several seeds, each value's standard deviation over them (n - 1 in the
    /// denominator); `None` with one seed.
    pub spread: Vec<Option<f64>>,
    /// The paper's numbers for this row in the same columns, where it gives them.
    pub paper: Vec<Option<f64>>,
}

/// A claim of the paper and whether this run supports it.
#[derive(Debug, Clone, Serialize)]
pub struct Claim {
    /// The claim, in words.
    pub claim: String,
    /// What the paper reports for it.
    pub paper: String,
    /// What this run measured.
    pub measured: String,
    /// Whether the measurement supports it: only a [`Verdict::Supported`] one.
    pub supported: bool,
    /// What the measurement says, differences within [`CLAIM_MARGIN`] being ties.
    pub verdict: Verdict,
}

/// A difference between two of a run's values counts only when it exceeds this share of
/// the smaller one (and at least [`CLAIM_FLOOR`]); a smaller one is a tie, which is not
/// support. Two per cent: about what a second training seed moves minADE by on the demo's
/// plan (docs/model.md's ablation log), so a single run cannot claim less.
pub const CLAIM_MARGIN: f64 = 0.02;

/// The smallest difference that counts (the tables' rounding).
pub const CLAIM_FLOOR: f64 = 1e-3;

/// What a run says about a claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The difference the claim states, beyond the margin.
    Supported,
    /// The opposite difference, beyond the margin.
    Contradicted,
    /// Within the margin: neither.
    Tie,
    /// A value is missing.
    NotMeasured,
}

impl Verdict {
    /// Whether `high` exceeds `low` by more than the margin ([`Verdict::Contradicted`] when
    /// it is below by more, [`Verdict::Tie`] in between): [`CLAIM_MARGIN`] of the smaller,
    /// at least [`CLAIM_FLOOR`], and at least `spread` (the two values' standard
    /// deviations over seeds, summed; 0 with one seed).
    pub fn above(high: Option<f64>, low: Option<f64>, spread: f64) -> Verdict {
        let Some((h, l)) = high.zip(low) else { return Verdict::NotMeasured };
        let margin = (CLAIM_MARGIN * h.abs().min(l.abs())).max(CLAIM_FLOOR).max(spread);
        if h - l > margin {
            Verdict::Supported
        } else if l - h > margin {
            Verdict::Contradicted
        } else {
            Verdict::Tie
        }
    }

    /// Whether `low` is below `high` by more than the margin.
    pub fn below(low: Option<f64>, high: Option<f64>, spread: f64) -> Verdict {
        Verdict::above(high, low, spread)
    }

    /// All of `parts`: supported when every one is, contradicted when any is, otherwise
    /// a tie (or not measured when one is missing).
    pub fn all(parts: &[Verdict]) -> Verdict {
        if parts.contains(&Verdict::NotMeasured) || parts.is_empty() {
            Verdict::NotMeasured
        } else if parts.iter().all(|&v| v == Verdict::Supported) {
            Verdict::Supported
        } else if parts.contains(&Verdict::Contradicted) {
            Verdict::Contradicted
        } else {
            Verdict::Tie
        }
    }

    /// A bound the claim states outright (`holds`), no margin involved.
    pub fn bound(holds: Option<bool>) -> Verdict {
        match holds {
            None => Verdict::NotMeasured,
            Some(true) => Verdict::Supported,
            Some(false) => Verdict::Contradicted,
        }
    }

    /// The report's word for it.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Supported => "yes",
            Verdict::Contradicted => "**no**",
            Verdict::Tie => "**no** (a tie, within the margin)",
            Verdict::NotMeasured => "**no** (not measured)",
        }
    }
}

/// The paper's Table 2 (ablation: KL, minADE, N_modes, H_Util, H_Yield, H_Follow, H_TTC)
/// and, for the rows it has, Table 1 (validation minFDE, miss rate, mAP).
fn paper_row(gt_loss: bool, method: &str) -> Vec<Option<f64>> {
    let table2: Option<[f64; 7]> = match (gt_loss, method) {
        (false, "FPS top 24") => Some([0.302, 1.370, 1.512, 0.182, 0.035, 0.018, 0.018]),
        (false, "FPS top 12") => Some([0.302, 1.168, 1.529, 0.573, 0.090, 0.053, 0.055]),
        (false, "NMS 2.5") => Some([0.302, 0.961, 1.575, 1.193, 0.142, 0.094, 0.086]),
        (false, "NMS 10") => Some([0.301, 1.166, 1.546, 0.700, 0.142, 0.073, 0.072]),
        (false, "NES 10") => Some([0.303, 0.944, 1.544, 1.228, 0.142, 0.096, 0.086]),
        (true, "NMS 2.5") => Some([0.104, 0.984, 2.069, 1.362, 0.162, 0.120, 0.120]),
        (true, "NMS 10") => Some([0.104, 1.203, 2.018, 1.015, 0.146, 0.116, 0.129]),
        (true, "NES 10") => Some([0.103, 0.978, 2.150, 1.374, 0.162, 0.121, 0.129]),
        _ => None,
    };
    let table1: Option<[f64; 3]> = match (gt_loss, method) {
        (false, "NMS 2.5") => Some([2.198, 0.508, 0.192]),
        (true, "NMS 2.5") => Some([2.238, 0.495, 0.182]),
        (true, "NES 10") => Some([2.146, 0.483, 0.193]),
        _ => None,
    };
    let t2 = |i: usize| table2.map(|t| t[i]);
    let t1 = |i: usize| table1.map(|t| t[i]);
    vec![t2(0), t2(1), t1(0), t1(1), t1(2), t2(2), t2(3), t2(4), t2(5), t2(6), None, None, None]
}

fn row_values(kl: Option<f64>, s: &SamplerReport) -> Vec<Option<f64>> {
    let f = |v: Option<f32>| v.map(f64::from);
    vec![
        kl,
        f(s.womd.min_ade),
        f(s.womd.min_fde),
        f(s.womd.miss_rate),
        f(s.womd.map),
        s.coverage.n_modes,
        s.coverage.h_util,
        Some(s.coverage.h_yield),
        Some(s.coverage.h_follow),
        Some(s.coverage.h_ttc),
        s.recall.map(|r| r.recall),
        s.recall.map(|r| r.weighted_recall),
        s.recall.map(|r| r.n_scenes as f64),
    ]
}

/// Model `m`'s (`MODELS` order) evaluation of every seed, the first seed's first.
fn model_reports(results: &StudyResults, m: usize) -> Vec<&EvalReport> {
    std::iter::once(&results.reports[m]).chain(results.seed_reports.iter().map(|r| &r[m])).collect()
}

/// The table's rows: (GT loss off, on) x the study's samplers; with several seeds, each
/// cell's mean and standard deviation over them.
pub fn rows(results: &StudyResults) -> Vec<Row> {
    let mut rows = Vec::new();
    for (m, _) in MODELS.iter().enumerate() {
        let report = &results.reports[m];
        let seeds = model_reports(results, m);
        for (i, s) in report.samplers.iter().enumerate() {
            let per_seed: Vec<Vec<Option<f64>>> =
                seeds.iter().map(|r| row_values(r.coverage_kl, &r.samplers[i])).collect();
            let (values, spread) = (0..COLUMNS.len()).map(|c| mean_and_spread(per_seed.iter().map(|v| v[c]))).unzip();
            rows.push(Row {
                gt_loss: m == 1,
                method: s.sampler.clone(),
                values,
                spread,
                paper: paper_row(m == 1, &s.sampler),
            });
        }
    }
    rows
}

/// The mean of the values and, with more than one, their standard deviation (n - 1); the
/// mean is `None` when any is.
fn mean_and_spread(values: impl Iterator<Item = Option<f64>>) -> (Option<f64>, Option<f64>) {
    let Some(v) = values.collect::<Option<Vec<f64>>>() else { return (None, None) };
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let spread = (v.len() > 1).then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), spread)
}

/// A row's value in `column` (`None` when the row or the value is missing).
pub(super) fn value(rows: &[Row], gt_loss: bool, method: &str, column: &str) -> Option<f64> {
    let c = COLUMNS.iter().position(|&x| x == column)?;
    rows.iter().find(|r| r.gt_loss == gt_loss && r.method == method).and_then(|r| r.values[c])
}

/// Rounds to the report's three decimals, so that "-0.000" reads 0.000 and comparisons
/// between rows only see differences the table shows.
fn round3(v: f64) -> f64 {
    let r = (v * 1000.0).round() / 1000.0;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// A value as the report's tables show it (three decimals, `-` when not measured).
pub(super) fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{:.3}", round3(v)))
}

/// The paper's claims, checked against this run's rows.
pub fn claims(results: &StudyResults, rows: &[Row]) -> Vec<Claim> {
    let mut c = Claims { rows, out: Vec::new() };
    coverage_claims(&mut c);
    accuracy_claims(results, &mut c);
    c.out
}

/// The claims checked so far against a run's rows.
struct Claims<'a> {
    rows: &'a [Row],
    out: Vec<Claim>,
}

impl Claims<'_> {
    /// A row's value, rounded as the tables show it.
    fn v(&self, gt_loss: bool, method: &str, column: &str) -> Option<f64> {
        value(self.rows, gt_loss, method, column).map(round3)
    }

    /// A row's standard deviation over seeds (0 with one seed).
    fn sd(&self, gt_loss: bool, method: &str, column: &str) -> f64 {
        let c = COLUMNS.iter().position(|&x| x == column);
        let row = self.rows.iter().find(|r| r.gt_loss == gt_loss && r.method == method);
        row.zip(c).and_then(|(r, c)| r.spread[c]).unwrap_or(0.0)
    }

    /// Whether cell `high` exceeds cell `low` (each `(gt_loss, method)`) in `column`
    /// beyond the margin and both spreads.
    fn above(&self, high: (bool, &str), low: (bool, &str), column: &str) -> Verdict {
        Verdict::above(
            self.v(high.0, high.1, column),
            self.v(low.0, low.1, column),
            self.sd(high.0, high.1, column) + self.sd(low.0, low.1, column),
        )
    }

    /// Adds a claim with its verdict.
    fn push(&mut self, claim: &str, paper: &str, measured: String, verdict: Verdict) {
        let supported = verdict == Verdict::Supported;
        self.out.push(Claim { claim: claim.into(), paper: paper.into(), measured, supported, verdict });
    }
}

/// The claims about coverage: the KL, N_modes, NES covering the most, the entropies.
fn coverage_claims(c: &mut Claims) {
    let (kl0, kl1) = (c.v(false, "NMS 2.5", "KL"), c.v(true, "NMS 2.5", "KL"));
    c.push(
        "The coverage loss lowers the held-out KL(q || q*).",
        "0.302 -> 0.104",
        format!("{} -> {}", fmt(kl0), fmt(kl1)),
        c.above((false, "NMS 2.5"), (true, "NMS 2.5"), "KL"),
    );
    let (n0, n1) = (c.v(false, "NMS 2.5", "N_modes"), c.v(true, "NMS 2.5", "N_modes"));
    c.push(
        "With the coverage loss, NMS (2.5 m) covers more equilibria.",
        "N_modes 1.575 -> 2.069",
        format!("N_modes {} -> {}", fmt(n0), fmt(n1)),
        c.above((true, "NMS 2.5"), (false, "NMS 2.5"), "N_modes"),
    );
    // The highest of the other rows.
    let best = c
        .rows
        .iter()
        .filter(|r| !(r.gt_loss && r.method == "NES 10"))
        .filter_map(|r| r.values[5].map(|n| (round3(n), r)))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(n, r)| (n, (r.gt_loss, r.method.clone())));
    let nes = c.v(true, "NES 10", "N_modes");
    c.push(
        "The coverage loss with NES covers more equilibria than any other row.",
        "N_modes 2.150, the highest",
        format!(
            "{} (highest of the others: {} with {})",
            fmt(nes),
            best.as_ref().map_or("-".into(), |b| format!("{} {}", if b.1 .0 { "game-aware" } else { "base" }, b.1 .1)),
            fmt(best.as_ref().map(|b| b.0))
        ),
        best.as_ref().map_or(Verdict::NotMeasured, |b| c.above((true, "NES 10"), (b.1 .0, &b.1 .1), "N_modes")),
    );
    let entropies = ["H_Util", "H_Yield", "H_Follow", "H_TTC"];
    let pairs: Vec<(Option<f64>, Option<f64>)> =
        entropies.iter().map(|col| (c.v(false, "NMS 2.5", col), c.v(true, "NMS 2.5", col))).collect();
    c.push(
        "The coverage loss raises all four semantic-diversity entropies (NMS 2.5 m).",
        "H_Util 1.193 -> 1.362, H_Yield 0.142 -> 0.162, H_Follow 0.094 -> 0.120, H_TTC 0.086 -> 0.120",
        entropies
            .iter()
            .zip(&pairs)
            .map(|(c, (a, b))| format!("{c} {} -> {}", fmt(*a), fmt(*b)))
            .collect::<Vec<_>>()
            .join(", "),
        Verdict::all(
            &entropies.iter().map(|col| c.above((true, "NMS 2.5"), (false, "NMS 2.5"), col)).collect::<Vec<_>>(),
        ),
    );
}

/// The claims about accuracy (minADE), the N_modes curve and the recall.
fn accuracy_claims(results: &StudyResults, c: &mut Claims) {
    let (a0, a1) = (c.v(false, "NMS 2.5", "minADE"), c.v(true, "NMS 2.5", "minADE"));
    c.push(
        "The coverage loss costs little accuracy: minADE (NMS 2.5 m) rises by at most 5 %.",
        "0.961 -> 0.984 m (+2.4 %)",
        format!(
            "{} -> {} m ({})",
            fmt(a0),
            fmt(a1),
            a0.zip(a1).map_or("-".into(), |(a, b)| format!("{:+.1} %", 100.0 * (b / a - 1.0)))
        ),
        Verdict::bound(a0.zip(a1).map(|(a, b)| b <= a * 1.05)),
    );
    let (f24, nms) = (c.v(false, "FPS top 24", "minADE"), c.v(false, "NMS 2.5", "minADE"));
    c.push(
        "FPS gives up accuracy: on the base model FPS (top 24) has a higher minADE than NMS (2.5 m).",
        "1.370 against 0.961 m",
        format!("{} against {} m", fmt(f24), fmt(nms)),
        c.above((false, "FPS top 24"), (false, "NMS 2.5"), "minADE"),
    );
    let nes0 = c.v(false, "NES 10", "minADE");
    c.push(
        "NES alone (base model) is more accurate than NMS (2.5 m).",
        "minADE 0.944 against 0.961 m",
        format!("minADE {} against {} m", fmt(nes0), fmt(nms)),
        c.above((false, "NMS 2.5"), (false, "NES 10"), "minADE"),
    );
    let base = &results.reports[0].samplers[sampler_index("NMS 2.5")];
    let game = &results.reports[1].samplers[sampler_index("NES 10")];
    let curve: Vec<(usize, Option<f64>, Option<f64>)> =
        base.curve.iter().zip(&game.curve).map(|(b, g)| (b.n_samples, b.n_modes, g.n_modes)).collect();
    // At every number of samples not below beyond the margin, and above beyond it at the last.
    let never_below: Vec<Verdict> = curve
        .iter()
        .map(|&(_, b, g)| match Verdict::below(g.map(round3), b.map(round3), 0.0) {
            Verdict::Supported => Verdict::Contradicted,
            Verdict::NotMeasured => Verdict::NotMeasured,
            _ => Verdict::Supported,
        })
        .collect();
    let last =
        curve.last().map_or(Verdict::NotMeasured, |&(_, b, g)| Verdict::above(g.map(round3), b.map(round3), 0.0));
    let verdict = Verdict::all(&[Verdict::all(&never_below), last]);
    c.push(
        "The game-aware predictor with NES covers at least as many equilibria as the base with NMS at every number of chosen samples, and more at 6 (Fig. 5).",
        "no plateau for NashFormer; the base plateaus around the fourth sample",
        curve.iter().map(|(n, b, g)| format!("{n}: {} vs {}", fmt(*g), fmt(*b))).collect::<Vec<_>>().join("; ")
            + if results.plan.seeds > 1 { " (the first seed's predictors)" } else { "" },
        verdict,
    );
    let (r0, r1) = (c.v(false, "NMS 2.5", "recall"), c.v(true, "NES 10", "recall"));
    c.push(
        "(The benchmark's own question, not a claim of the paper) Game-aware + NES recalls more of the ground-truth outcomes than base + NMS (2.5 m).",
        "not measured in the paper (WOMD has one logged future per scene)",
        format!("recall {} -> {}", fmt(r0), fmt(r1)),
        c.above((true, "NES 10"), (false, "NMS 2.5"), "recall"),
    );
}

fn markdown_table(rows: &[Row], paper: bool) -> String {
    let mut s = String::from("| GT loss | method |");
    for c in COLUMNS {
        let _ = write!(s, " {c} |");
    }
    s += "\n|---|---|";
    s += &"---:|".repeat(COLUMNS.len());
    s += "\n";
    for r in rows {
        let values = if paper { &r.paper } else { &r.values };
        if paper && values.iter().all(Option::is_none) {
            continue;
        }
        let _ = write!(s, "| {} | {} |", if r.gt_loss { "yes" } else { "no" }, r.method);
        for (i, (c, v)) in COLUMNS.iter().zip(values).enumerate() {
            let spread = if paper { None } else { r.spread[i] };
            let text = match (*c, v, spread) {
                ("scenes", Some(v), _) => format!("{v:.0}"),
                (_, Some(_), Some(sd)) => format!("{} ± {}", fmt(*v), fmt(Some(sd))),
                _ => fmt(*v),
            };
            let _ = write!(s, " {text} |");
        }
        s += "\n";
    }
    s
}

/// Writes `report.md` and `report.json` into the study directory; returns the markdown's path.
pub fn write(results: &StudyResults, pictures: &[Picture]) -> anyhow::Result<PathBuf> {
    let rows = rows(results);
    let claims = claims(results, &rows);
    let mut md = markdown_intro(results);
    md += &markdown_tables(results, &rows);
    md += &markdown_claims(&claims, &rows, results.plan.seeds);
    md += &markdown_closing(results, pictures);
    let dir = &results.dir;
    let json = report_json(results, &rows, &claims, pictures)?;
    write_text(&dir.join("report.json"), &serde_json::to_string_pretty(&json)?)?;
    let path = dir.join("report.md");
    write_text(&path, &md)?;
    Ok(path)
}

/// The markdown's title and the paragraph describing the run.
fn markdown_intro(results: &StudyResults) -> String {
    let plan = &results.plan;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut md = String::new();
    let _ = writeln!(md, "# NashFormer ablation on the built-in interactive benchmark (`{}`)\n", plan.name);
    let _ = writeln!(
        md,
        "{} training, {} validation and {} test scenes of the built-in benchmark (seeds {}, {}, {}); \
         predictor preset `{}` with K = {} joint queries, {} steps of {} scenes for each predictor, {}; \
         coverage loss weight gamma = {} for the game-aware one{}, its target's temperature rho = {}; Mean Shift \
         bandwidth {} m{}. \
         Ran in {:.0} s on {} CPU core(s) ({}).\n",
        plan.train_scenes,
        plan.val_scenes,
        plan.test_scenes,
        plan.seed,
        plan.seed + 1,
        plan.seed + 2,
        plan.preset,
        plan.n_queries,
        plan.predictor_steps,
        plan.batch_size,
        match plan.seeds {
            1 => format!("both from seed {}", plan.seed),
            n => format!(
                "{n} of each from seeds {} to {} (each cell: mean ± standard deviation)",
                plan.seed,
                plan.seed + n as u64 - 1
            ),
        },
        plan.gamma,
        match (plan.game_steps, plan.branch_step()) {
            (Some(g), Some(at)) => format!(
                " in its last {g} steps, branched from the base predictor's run at step {at} (the same weights, \
                 optimizer state and batches up to there)"
            ),
            _ => String::new(),
        },
        plan.rho,
        plan.bandwidth,
        match plan.min_mass {
            m if m > 0.0 => format!(", equilibria holding at least {m} of the predictor's probability"),
            _ => String::new(),
        },
        results.total_seconds,
        cores,
        std::env::consts::ARCH
    );
    md
}

/// The markdown's sections with this run's table, the baselines and the paper's numbers.
fn markdown_tables(results: &StudyResults, rows: &[Row]) -> String {
    let mut md = String::from("## This run\n\n");
    md += &markdown_table(rows, false);
    md += "\nKL: the coverage loss KL(q || q*) of the model's K joint samples on the test scenes (the same for every \
           sampling method of a model). N_modes and H_Util use each scene's equilibria found by Mean Shift on the \
           model's own K samples scored by the utility model; H_Yield, H_Follow and H_TTC use the post-hoc \
           labelers; recall is the share of the scene's ground-truth outcomes (probability >= 0.05) that some \
           chosen sample realises, plain and probability-weighted. minADE, minFDE, miss rate and mAP are the \
           official WOMD joint metrics of the 6 chosen modes (mean over the reported breakdowns).\n\n";
    md += &equilibria_section(results);
    md += &baselines::section(results, rows);
    md += "## The paper's numbers for the same rows (WOMD interactive validation, quoted as reference)\n\n";
    md += &markdown_table(rows, true);
    md += "\nKL, minADE, N_modes and the entropies from the paper's Table 2 (ablation); minFDE, miss rate and mAP \
           from its Table 1 where it has the row (its Table 1 gives the game-aware NMS row a minADE of 0.978, \
           Table 2 0.984). The scales differ: the paper's predictor is trained for days on WOMD, this one for \
           minutes on the built-in benchmark, so compare directions, not values.\n\n";
    md
}

/// Which equilibria of a model's evaluation a row of the equilibria's table shows.
type OutcomesOf = fn(&EvalReport) -> Option<&EquilibriumMeans>;

/// The markdown's section on the equilibria themselves: how Mean Shift's modes of each
/// model's K samples map to the benchmark's true outcomes (each cell a mean ± standard
/// deviation over the seeds where there are several).
fn equilibria_section(results: &StudyResults) -> String {
    let mut md = String::from(
        "### The equilibria against the true outcomes\n\n| model | equilibria per scene | true outcomes per scene \
         | precision | recall | weighted recall | equilibria per realised outcome | scenes |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (m, model) in MODELS.iter().enumerate() {
        let seeds = model_reports(results, m);
        let pick: [(String, OutcomesOf); 2] = [
            (String::from(*model), |r| r.equilibrium_outcomes.as_ref()),
            (format!("{model}: its K samples, each its own"), |r| r.sample_outcomes.as_ref()),
        ];
        for (name, get) in pick {
            let found: Vec<&EquilibriumMeans> = seeds.iter().filter_map(|r| get(r)).collect();
            let Some(first) = found.first() else { continue };
            let cell = |value: fn(&EquilibriumMeans) -> Option<f64>, digits: usize| -> String {
                match mean_and_spread(found.iter().map(|e| value(e))) {
                    (Some(mean), Some(sd)) => format!("{mean:.digits$} ± {sd:.digits$}"),
                    (Some(mean), None) => format!("{mean:.digits$}"),
                    _ => "-".into(),
                }
            };
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {} | {} | {} | {} | {} |",
                cell(|e| Some(e.n_equilibria), 2),
                cell(|e| Some(e.n_outcomes), 2),
                cell(|e| Some(e.precision), 3),
                cell(|e| Some(e.recall), 3),
                cell(|e| Some(e.weighted_recall), 3),
                cell(|e| e.duplicates, 3),
                first.n_scenes
            );
        }
    }
    md += "\nEach equilibrium is labelled with the outcome classes its trajectory realises (both routes, who \
           passes the conflict point first). Precision: the share of equilibria that realise some true outcome \
           (probability >= 0.05); recall: the share of true outcomes some equilibrium realises. N_modes above counts \
           equilibria among the 6 chosen samples; compare it with the true outcomes per scene, not with 6. The \
           rows of the K samples take each sample as its own equilibrium: what any equilibria made of them can \
           reach.\n\n";
    md
}

/// The markdown's section with the paper's claims against this run.
fn markdown_claims(claims: &[Claim], rows: &[Row], seeds: usize) -> String {
    let mut md = String::from("## The paper's claims against this run\n\n");
    if predictors_indistinguishable(rows) {
        md += "**Warning: the base and the game-aware predictor tie in every measured cell of every method** \
               (within the margin below): this run cannot tell them apart, most likely because it is too short \
               to train either. No claim below that compares them can be supported.\n\n";
    }
    md += "| claim | paper | this run | supported |\n|---|---|---|---|\n";
    for c in claims {
        let _ = writeln!(md, "| {} | {} | {} | {} |", c.claim, c.paper, c.measured, c.verdict.word());
    }
    let n_yes = claims.iter().filter(|c| c.supported).count();
    let _ = writeln!(
        md,
        "\n{n_yes} of {} supported by this run. A difference counts only beyond {:.0} % of the smaller value \
         (and at least {CLAIM_FLOOR}, the tables' rounding){}; a smaller one is a tie, and a tie is not support.\n",
        claims.len(),
        100.0 * CLAIM_MARGIN,
        match seeds {
            1 => ". One seed per model: run with `--seeds 3` to see the spread".to_string(),
            n => format!(" and beyond the two cells' standard deviations over the {n} seeds, summed"),
        }
    );
    md
}

/// Whether every row of the base predictor ties with the game-aware one's for the same
/// method in every column both measure (see [`Verdict::above`]).
fn predictors_indistinguishable(rows: &[Row]) -> bool {
    let c = Claims { rows, out: Vec::new() };
    let methods: Vec<&str> = rows
        .iter()
        .filter(|b| !b.gt_loss && rows.iter().any(|g| g.gt_loss && g.method == b.method))
        .map(|b| b.method.as_str())
        .collect();
    !methods.is_empty()
        && methods.iter().all(|&m| {
            COLUMNS
                .iter()
                .filter(|&&col| col != "scenes")
                .all(|col| matches!(c.above((true, m), (false, m), col), Verdict::Tie | Verdict::NotMeasured))
        })
}

/// The markdown's pictures, stage times, utility model summary and file list.
fn markdown_closing(results: &StudyResults, pictures: &[Picture]) -> String {
    let mut md = String::from("## Pictures\n\n");
    for p in pictures {
        let _ = writeln!(md, "![{}]({})\n\n{}\n", p.path, p.path, p.caption);
    }
    md += "## Stages\n\n| stage | seconds |\n|---|---:|\n";
    for t in &results.times {
        let _ =
            writeln!(md, "| {} | {} |", t.stage, if t.reused { "reused".into() } else { format!("{:.1}", t.seconds) });
    }
    let u = &results.utility;
    let _ = writeln!(
        md,
        "\nUtility model: {} training (state, action) pairs, IRL loss {:.3} -> {:.3}{}.\n",
        u.pairs,
        u.first_loss,
        u.last_loss,
        u.held_out.map_or(String::new(), |[a, b]| format!(
            "; held-out mean log-likelihood of the logged actions {a:.3} against {b:.3} with 1.5 m/s^2 more acceleration"
        ))
    );
    let _ = writeln!(
        md,
        "Files: `plan.json`, `data/` (the splits), `intention_points.json`, `utility/`, `runs/base` and `runs/game` \
         (checkpoints, `metrics.jsonl`), `{}`, `report.json`, `pictures/`.",
        baselines::TEMPLATES_FILE
    );
    md
}

/// The value written to `report.json`.
fn report_json(
    results: &StudyResults,
    rows: &[Row],
    claims: &[Claim],
    pictures: &[Picture],
) -> anyhow::Result<serde_json::Value> {
    let evaluations = MODELS
        .iter()
        .zip(&results.reports)
        .map(|(m, r)| Ok((m.to_string(), serde_json::to_value(r)?)))
        .collect::<serde_json::Result<serde_json::Map<_, _>>>()?;
    Ok(serde_json::json!({
        "plan": results.plan,
        "columns": COLUMNS,
        "rows": rows,
        "claims": claims,
        "evaluations": evaluations,
        "baselines": results.baselines.scores,
        "ceiling": results.baselines.ceiling,
        "baseline_fit": { "split": "train", "n_fit_scenes": results.baselines.n_fit_scenes,
                          "n_skipped": results.baselines.n_fit_skipped },
        "baseline_margins": baselines::margins(results, rows),
        "utility": results.utility,
        "stages": results.times,
        "total_seconds": results.total_seconds,
        "pictures": pictures,
    }))
}

fn write_text(path: &Path, text: &str) -> anyhow::Result<()> {
    nashformer_scene::write_atomically(path, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_difference_counts_only_beyond_the_margin() {
        // 2 % of the smaller value: 2.0 against 2.05 differs by 0.05 > 0.04, 2.03 by 0.03.
        assert_eq!(Verdict::above(Some(2.05), Some(2.0), 0.0), Verdict::Supported);
        assert_eq!(Verdict::above(Some(2.03), Some(2.0), 0.0), Verdict::Tie);
        assert_eq!(Verdict::above(Some(2.0), Some(2.0), 0.0), Verdict::Tie, "a tie is not support");
        assert_eq!(Verdict::above(Some(1.9), Some(2.0), 0.0), Verdict::Contradicted);
        assert_eq!(Verdict::below(Some(1.9), Some(2.0), 0.0), Verdict::Supported);
        assert_eq!(Verdict::above(None, Some(2.0), 0.0), Verdict::NotMeasured);
        // Near zero the floor (the tables' rounding) decides: 0.0015 against 0.001 counts.
        assert_eq!(Verdict::above(Some(0.0015), Some(0.001), 0.0), Verdict::Tie);
        assert_eq!(Verdict::above(Some(0.0025), Some(0.001), 0.0), Verdict::Supported);
        // With seeds, the spread decides beyond the stated margin: 2.05 against 2.0 with
        // standard deviations summing to 0.06 is a tie.
        assert_eq!(Verdict::above(Some(2.05), Some(2.0), 0.06), Verdict::Tie);
        assert_eq!(Verdict::above(Some(2.1), Some(2.0), 0.06), Verdict::Supported);
    }

    #[test]
    fn all_parts_must_hold() {
        use Verdict::*;
        assert_eq!(Verdict::all(&[Supported, Supported]), Supported);
        assert_eq!(Verdict::all(&[Supported, Tie]), Tie);
        assert_eq!(Verdict::all(&[Tie, Contradicted]), Contradicted);
        assert_eq!(Verdict::all(&[Supported, NotMeasured]), NotMeasured);
        assert_eq!(Verdict::all(&[]), NotMeasured);
        assert_eq!(Verdict::bound(Some(true)), Supported);
        assert_eq!(Verdict::bound(Some(false)), Contradicted);
    }

    /// A claim whose two rows are equal is a tie in the report, not support.
    #[test]
    fn equal_rows_support_nothing() {
        let row = |gt_loss: bool, method: &str| Row {
            gt_loss,
            method: method.into(),
            values: vec![Some(1.0); COLUMNS.len()],
            spread: vec![None; COLUMNS.len()],
            paper: vec![None; COLUMNS.len()],
        };
        let rows: Vec<Row> =
            [false, true].iter().flat_map(|&g| ["NMS 2.5", "NES 10", "FPS top 24"].map(|m| row(g, m))).collect();
        let mut c = Claims { rows: &rows, out: Vec::new() };
        coverage_claims(&mut c);
        assert!(!c.out.is_empty());
        for claim in &c.out {
            assert_eq!(claim.verdict, Verdict::Tie, "{}", claim.claim);
            assert!(!claim.supported);
        }
        assert!(predictors_indistinguishable(&rows), "equal rows: the report warns");
        assert!(markdown_claims(&c.out, &rows, 1).contains("cannot tell them apart"));
        let mut apart = rows.clone();
        apart[3].values[1] = Some(1.5); // the game-aware NMS 2.5 row's minADE
        assert!(!predictors_indistinguishable(&apart));
        assert!(!markdown_claims(&c.out, &apart, 1).contains("cannot tell them apart"));
    }
}
