//! Command-line arguments and dispatch: one file per command, each turning its arguments
//! into a job for one library call.

mod analyze;
mod baseline;
mod demo;
mod eval;
mod export_batch;
mod generate;
mod inspect;
mod intention;
mod metrics;
mod plot;
mod predict;
mod train;
mod train_utility;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// NashFormer: game-theoretic joint trajectory prediction for the Waymo Open Motion Dataset.
#[derive(Debug, Parser)]
#[command(name = "nashformer", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The whole pipeline on the built-in benchmark: data, utility model, base and game-aware
    /// predictors, FPS / NMS / NES evaluation, report.md with tables and pictures.
    Demo(demo::DemoArgs),
    /// Longer studies: `experiment ablation --preset small --out DIR`.
    Experiment(demo::ExperimentArgs),
    /// Generate the built-in interactive benchmark (WOMD Scenario files + labels).
    Generate(generate::GenerateArgs),
    /// Summarize the scenarios of WOMD Scenario TFRecord files.
    Inspect(inspect::InspectArgs),
    /// Draw a bird's-eye picture of one scenario to a PNG file.
    Plot(plot::PlotArgs),
    /// The game analysis (Mean Shift modes, LNE labels, histograms, NES) of any model's predictions.
    Analyze(analyze::AnalyzeArgs),
    /// Train the game module's utility (advantage) model with the IRL loss on logged trajectories.
    TrainUtility(train_utility::TrainUtilityArgs),
    /// Evaluate a trained run with the WOMD metrics, for one or more sampling methods.
    Eval(eval::EvalArgs),
    /// Predict every scenario with a trained run: a predictions file (JSON lines) or a Waymo
    /// interaction challenge submission.
    Predict(predict::PredictArgs),
    /// Joint intention points: k-means over the training set's joint endpoint pairs.
    IntentionPoints(intention::IntentionArgs),
    /// Train the joint predictor (checkpoints, metrics.jsonl and config in the run directory).
    Train(train::TrainArgs),
    /// Score joint predictions of any model with the official WOMD metrics (JSON in, JSON out).
    Metrics(metrics::MetricsArgs),
    /// Predict with a non-learned baseline (cv, cv-braking, lane-templates); writes the
    /// JSON input of `metrics`.
    Baseline(baseline::BaselineArgs),
    /// One batch of a run's inputs, outputs, losses and gradients in a safetensors file,
    /// for an independent implementation to check against (scripts/torch_reference.py).
    ExportBatch(export_batch::ExportBatchArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Demo(args) => demo::run_demo(args),
        Command::Experiment(args) => demo::run_experiment(args),
        Command::Generate(args) => generate::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Metrics(args) => metrics::run(args),
        Command::Baseline(args) => baseline::run(args),
        Command::Train(args) => train::run_cli(args),
        Command::Eval(args) => eval::run(args),
        Command::Predict(args) => predict::run(args),
        Command::Analyze(args) => analyze::run(args),
        Command::TrainUtility(args) => train_utility::run(args),
        Command::IntentionPoints(args) => intention::run(args),
        Command::ExportBatch(args) => export_batch::run(args),
    }
}
