//! `nashformer baseline --kind cv|cv-braking|lane-templates --data FILES --out FILE
//! [--fit FILES | --fit TEMPLATES.json] [--save-templates FILE]`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use nashformer_baselines::BaselineKind;

use nashformer_train::evaluation::baselines::{
    load_scenarios, resolve_templates, run_baseline, write_metrics_input, TemplateSource,
};

/// Which baseline (the names of `nashformer_baselines::BaselineKind`).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum KindArg {
    /// Constant velocity, one joint mode.
    Cv,
    /// Constant heading, braking at 0 / 1.5 / 3 m/s^2, six joint modes.
    CvBraking,
    /// Lane-graph routes with keep / slow / stop profiles, six joint templates per scene.
    LaneTemplates,
}

impl From<KindArg> for BaselineKind {
    fn from(kind: KindArg) -> Self {
        match kind {
            KindArg::Cv => BaselineKind::Cv,
            KindArg::CvBraking => BaselineKind::CvBraking,
            KindArg::LaneTemplates => BaselineKind::LaneTemplates,
        }
    }
}

/// Arguments of `baseline`.
#[derive(Debug, clap::Args)]
pub struct BaselineArgs {
    /// The baseline.
    #[arg(long, value_enum)]
    kind: KindArg,
    /// Scenario TFRecord files or directories to predict.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Where to write the predictions with their ground truth: the JSON input of
    /// `nashformer metrics`.
    #[arg(long)]
    out: PathBuf,
    /// lane-templates only: scenario files or directories to fit the joint templates on
    /// (their logged futures, no labels), or one templates JSON from --save-templates.
    /// Without it, the unfitted default templates.
    #[arg(long, num_args = 1..)]
    fit: Vec<PathBuf>,
    /// lane-templates only: write the templates used (fitted or loaded) to this JSON file.
    #[arg(long)]
    save_templates: Option<PathBuf>,
}

pub fn run(args: BaselineArgs) -> anyhow::Result<ExitCode> {
    let kind = BaselineKind::from(args.kind);
    let lane = kind == BaselineKind::LaneTemplates;
    if !lane && (!args.fit.is_empty() || args.save_templates.is_some()) {
        bail!("--fit and --save-templates are for --kind lane-templates only, not {kind}");
    }
    let templates = if lane { Some(resolve_templates(&TemplateSource::from_inputs(&args.fit))?) } else { None };
    if let Some(templates) = &templates {
        // The head of the ranking: what most scenes get.
        for t in templates.templates.iter().take(8) {
            eprintln!("  {} + {}: confidence {:.3}", t.agents[0], t.agents[1], t.confidence);
        }
    }
    if let (Some(path), Some(templates)) = (&args.save_templates, &templates) {
        templates.save(path)?;
        eprintln!("templates written to {}", path.display());
    }
    let scenarios = load_scenarios(&args.data)?;
    let run = run_baseline(kind, &scenarios, templates.as_ref())?;
    write_metrics_input(&args.out, &run.predictions)?;
    let s = &run.score;
    let number = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    println!(
        "baseline {kind}: {} scenes scored, {} skipped (no target pair); minADE {} minFDE {} miss rate {} mAP {}; wrote {}",
        s.n_scenes,
        s.n_skipped,
        number(s.min_ade),
        number(s.min_fde),
        number(s.miss_rate),
        number(s.map),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
