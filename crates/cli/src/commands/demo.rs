//! `nashformer demo [--out DIR] [--quick]` and `nashformer experiment ablation --preset NAME
//! --out DIR`: the ablation study of the paper's Table 2 on the built-in benchmark.

use std::path::PathBuf;
use std::process::ExitCode;

use nashformer_study::{self as study, Plan};

/// Sizes that replace the plan's (for shorter or longer runs).
#[derive(Debug, clap::Args)]
pub struct PlanOverrides {
    /// Generated training scenes.
    #[arg(long)]
    train_scenes: Option<u64>,
    /// Generated validation scenes.
    #[arg(long)]
    val_scenes: Option<u64>,
    /// Generated test scenes (the report's numbers).
    #[arg(long)]
    test_scenes: Option<u64>,
    /// Optimiser steps of each predictor.
    #[arg(long)]
    steps: Option<usize>,
    /// Of them, the steps the game-aware predictor trains with the coverage loss after
    /// branching from the base predictor (by default the plan's share of --steps).
    #[arg(long)]
    game_steps: Option<usize>,
    /// Optimiser steps of the utility model.
    #[arg(long)]
    utility_steps: Option<usize>,
    /// Joint motion queries K.
    #[arg(long)]
    queries: Option<usize>,
    /// Seed of the data and both predictors.
    #[arg(long)]
    seed: Option<u64>,
    /// Weight of the coverage loss in the game-aware predictor (10, the paper's, by default).
    #[arg(long)]
    gamma: Option<f64>,
    /// Mean Shift bandwidth in metres (10 by default).
    #[arg(long)]
    bandwidth: Option<f32>,
    /// The least share of a predictor's probability an equilibrium must hold (0.05 by
    /// default; 0 keeps every mode Mean Shift finds, eq. 12 as written).
    #[arg(long)]
    min_mass: Option<f32>,
    /// Temperature of the coverage loss's target over the equilibria's standardised
    /// advantages (0.1 by default; 1 is eq. 14's, which costs the game-aware predictor more
    /// accuracy, docs/game.md).
    #[arg(long)]
    rho: Option<f32>,
    /// Predictors of each kind, from seeds seed, seed + 1, ... (1 by default): every cell
    /// of the report becomes a mean and standard deviation, and a claim needs a difference
    /// beyond both spreads. Each seed adds both predictors' training time.
    #[arg(long)]
    seeds: Option<usize>,
}

impl PlanOverrides {
    fn apply(&self, mut plan: Plan) -> Plan {
        plan.train_scenes = self.train_scenes.unwrap_or(plan.train_scenes);
        plan.val_scenes = self.val_scenes.unwrap_or(plan.val_scenes);
        plan.test_scenes = self.test_scenes.unwrap_or(plan.test_scenes);
        if let Some(steps) = self.steps {
            plan.game_steps = plan.game_steps.map(|g| (g * steps / plan.predictor_steps).max(1));
            plan.predictor_steps = steps;
            plan.validate_every = plan.validate_every.min(steps.div_ceil(2).max(1));
        }
        plan.game_steps = self.game_steps.or(plan.game_steps);
        plan.utility_steps = self.utility_steps.unwrap_or(plan.utility_steps);
        plan.n_queries = self.queries.unwrap_or(plan.n_queries);
        plan.seed = self.seed.unwrap_or(plan.seed);
        plan.gamma = self.gamma.unwrap_or(plan.gamma);
        plan.bandwidth = self.bandwidth.unwrap_or(plan.bandwidth);
        plan.min_mass = self.min_mass.unwrap_or(plan.min_mass);
        plan.rho = self.rho.unwrap_or(plan.rho);
        plan.seeds = self.seeds.unwrap_or(plan.seeds);
        plan
    }
}

/// Arguments of `demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// The study directory (data, models, report.md, pictures/); a rerun reuses what is complete.
    #[arg(long, default_value = "nashformer-demo")]
    out: PathBuf,
    /// A smaller run of under a minute on 2 CPU cores (23 s measured), for smoke tests.
    #[arg(long)]
    quick: bool,
    #[command(flatten)]
    sizes: PlanOverrides,
}

/// Arguments of `experiment`.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    which: Experiment,
}

#[derive(Debug, clap::Subcommand)]
enum Experiment {
    /// The ablation of the paper's Table 2, larger and longer than `demo`.
    Ablation {
        /// The predictor preset: tiny, small or paper.
        #[arg(long, default_value = "small")]
        preset: String,
        /// The study directory; a rerun reuses what is complete.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        sizes: PlanOverrides,
    },
}

fn finish(plan: &Plan, out: &std::path::Path) -> anyhow::Result<ExitCode> {
    let report = study::run(plan, out)?;
    eprintln!("\nreport: {}", report.display());
    println!("{}", report.display());
    Ok(ExitCode::SUCCESS)
}

pub fn run_demo(args: DemoArgs) -> anyhow::Result<ExitCode> {
    let plan = args.sizes.apply(if args.quick { Plan::quick() } else { Plan::demo() });
    finish(&plan, &args.out)
}

pub fn run_experiment(args: ExperimentArgs) -> anyhow::Result<ExitCode> {
    match args.which {
        Experiment::Ablation { preset, out, sizes } => {
            let plan = sizes.apply(Plan::ablation(&preset)?);
            finish(&plan, &out)
        }
    }
}
