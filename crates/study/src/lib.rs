//! The ablation study of the paper's Table 2 on the built-in benchmark: generate splits,
//! compute joint intention points, train the utility model, train a base predictor
//! (gamma = 0) and a game-aware one (gamma > 0) from the same seed (with
//! [`Plan::game_steps`], one run shared up to the last steps, which each continues alone:
//! the game-aware one with the coverage loss), evaluate both with
//! FPS (top 24, top 12), NMS (2.5 m, 10 m) and NES (10 m), score the non-learned
//! baselines on the same test scenes, and write `report.md`, `report.json` and pictures.
//! `nashformer demo` and `nashformer experiment ablation` run it with different [`Plan`]s.
//!
//! Every stage leaves its output in the study directory and a rerun reuses what is
//! complete (an interrupted training resumes from its checkpoint).

mod baselines;
mod figures;
pub mod plan;
mod report;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use candle_core::Device;
use nashformer_model::{intention_points, ModelConfig};
use nashformer_sampling::Sampler;
use nashformer_sim::{generate, GenerateOptions, SimConfig};

use nashformer_train::config::{GameConfig, TrainConfig, DEFAULT_CANDIDATE_LAYERS};
use nashformer_train::data::{tfrecord_files, Dataset};
use nashformer_train::evaluation::{self, BenchmarkLabels, EvalReport, EvalSettings, SceneDetail};
use nashformer_train::game::GameModule;
use nashformer_train::predictor::TrainRun;
use nashformer_train::progress::Progress;
use nashformer_train::utility::{train_utility, UtilityJob, UtilitySummary};
use nashformer_train::{checkpoint, load_trained};

pub use baselines::StudyBaselines;
pub use plan::Plan;

/// The two predictors of the study.
pub const MODELS: [&str; 2] = ["base", "game"];

/// The sampling methods of the paper's ablation, in table order.
pub fn samplers() -> Vec<Sampler> {
    vec![
        Sampler::Fps { top_k: 24 },
        Sampler::Fps { top_k: 12 },
        Sampler::Nms { threshold: 2.5 },
        Sampler::Nms { threshold: 10.0 },
        Sampler::Nes { threshold: 10.0 },
    ]
}

/// Index of a sampler (by label, e.g. `NMS 2.5`) in [`samplers`].
pub fn sampler_index(label: &str) -> usize {
    samplers().iter().position(|s| s.label() == label).expect("the study's sampler list has it")
}

/// Wall time of one stage.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StageTime {
    /// The stage.
    pub stage: String,
    /// Seconds it took in this run (0 when its output was reused).
    pub seconds: f64,
    /// Whether a previous run's output was reused.
    pub reused: bool,
}

/// What a finished study holds, for the report.
pub struct StudyResults {
    /// The plan.
    pub plan: Plan,
    /// The study directory.
    pub dir: PathBuf,
    /// The utility model's training summary.
    pub utility: UtilitySummary,
    /// Per model (`MODELS` order): its evaluation on the test split (the first seed's).
    pub reports: Vec<EvalReport>,
    /// With [`Plan::seeds`] > 1, per further seed (`seed + 1`, ...) both models' evaluations.
    pub seed_reports: Vec<Vec<EvalReport>>,
    /// Per model: the kept test scenes.
    pub details: Vec<Vec<SceneDetail>>,
    /// The baselines on the test split's scenes.
    pub baselines: StudyBaselines,
    /// The test split.
    pub test: Dataset,
    /// Stage wall times.
    pub times: Vec<StageTime>,
    /// Total wall time (s).
    pub total_seconds: f64,
}

struct Stages {
    times: Vec<StageTime>,
    n: usize,
    done: usize,
}

impl Stages {
    fn start(&mut self, what: &str) -> Instant {
        self.done += 1;
        eprintln!("\n[{}/{}] {what}", self.done, self.n);
        Instant::now()
    }

    fn finish(&mut self, what: &str, started: Instant, reused: bool) {
        let seconds = if reused { 0.0 } else { started.elapsed().as_secs_f64() };
        if reused {
            eprintln!("  (reused from an earlier run)");
        }
        self.times.push(StageTime { stage: what.into(), seconds, reused });
    }
}

/// Generates a split unless the directory already holds it (same size and seed).
fn split(dir: &Path, n_scenes: u64, seed: u64) -> anyhow::Result<bool> {
    let manifest = dir.join("manifest.json");
    if let Ok(text) = std::fs::read_to_string(&manifest) {
        let m: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        if m["n_scenes"] == n_scenes && m["seed"] == seed {
            return Ok(true);
        }
    }
    let opts = GenerateOptions {
        out: dir.to_path_buf(),
        n_scenes,
        seed,
        shard_size: 500,
        config: SimConfig::default(),
        overwrite: true,
    };
    let mut progress = Progress::stderr();
    generate(&opts, &mut |done, total| progress.update(&format!("  {}: {done}/{total} scenes", dir.display())))
        .map_err(|e| anyhow::anyhow!("generating {}: {e}", dir.display()))?;
    progress.finish();
    Ok(false)
}

/// The training config of one of the study's predictors.
fn predictor_config(plan: &Plan, points: &[[f32; 4]], utility: &Path, gamma: f64) -> anyhow::Result<TrainConfig> {
    let mut cfg = TrainConfig::preset(&plan.preset)?;
    cfg.model.n_queries = points.len();
    cfg.model.intention_points = points.to_vec();
    cfg.seed = plan.seed;
    cfg.optim.steps = plan.predictor_steps;
    cfg.optim.batch_size = plan.batch_size;
    cfg.optim.learning_rate = plan.learning_rate;
    cfg.optim.warmup_steps = (plan.predictor_steps / 20).clamp(1, 50);
    // Halve the rate for the last third, and again for the last sixth.
    cfg.optim.decay_steps = vec![plan.predictor_steps * 2 / 3, plan.predictor_steps * 5 / 6];
    cfg.optim.log_every = (plan.predictor_steps / 100).clamp(1, 10);
    cfg.optim.validate_every = plan.validate_every;
    cfg.optim.checkpoint_every = plan.validate_every.max(1);
    // Both predictors carry the utility model so that validation reports the coverage KL;
    // only the game-aware one trains with it (gamma = 0 measures it only).
    cfg.game = Some(GameConfig {
        utility: utility.to_path_buf(),
        gamma,
        bandwidth: plan.bandwidth,
        rho: plan.rho,
        scale: plan.scale,
        kernel: Default::default(),
        min_mass: plan.min_mass,
        score_every: 1,
        candidate_layers: DEFAULT_CANDIDATE_LAYERS,
    });
    Ok(cfg)
}

/// Trains one predictor up to step `stop` (its config's last step, or where the game-aware
/// one branches from the base), resuming or reusing what an earlier run left.
fn train_predictor(cfg: TrainConfig, data: [&Path; 2], out: &Path, stop: usize) -> anyhow::Result<bool> {
    let mut resume = false;
    if let Some(found) = checkpoint::latest(out) {
        let saved = checkpoint::load_config(&found)?;
        if saved != cfg {
            bail!("{} holds a run with a different config; remove it or choose another --out", out.display());
        }
        if checkpoint::load_state(&found)?.step >= stop {
            return Ok(true);
        }
        resume = true;
    }
    nashformer_train::train_predictor(TrainRun {
        max_steps: (stop < cfg.optim.steps).then_some(stop),
        cfg,
        train_files: tfrecord_files(&[data[0].to_path_buf()])?,
        val_files: tfrecord_files(&[data[1].to_path_buf()])?,
        out: out.to_path_buf(),
        resume,
        overwrite: false,
        device: Device::Cpu,
        skip_corrupt: false,
    })?;
    Ok(false)
}

/// The study's three benchmark splits.
struct Splits {
    train: PathBuf,
    val: PathBuf,
    test: PathBuf,
}

/// Checks `plan.json` against the plan of an earlier run in `dir`, writes it and announces the study.
fn save_plan(plan: &Plan, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let plan_path = dir.join("plan.json");
    if let Ok(text) = std::fs::read_to_string(&plan_path) {
        let saved: Option<Plan> = serde_json::from_str(&text).ok();
        if saved.as_ref() != Some(plan) {
            bail!(
                "{} holds a study with a different plan ({}); remove it or choose another --out",
                dir.display(),
                plan_path.display()
            );
        }
    }
    let text = serde_json::to_string_pretty(plan)?;
    nashformer_scene::write_atomically(&plan_path, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    eprintln!(
        "study `{}` in {}: {} train / {} val / {} test scenes, preset {} with K = {}, {} steps per predictor",
        plan.name,
        dir.display(),
        plan.train_scenes,
        plan.val_scenes,
        plan.test_scenes,
        plan.preset,
        plan.n_queries,
        plan.predictor_steps
    );
    Ok(())
}

/// Stage: generates the train, val and test splits.
fn generate_splits(plan: &Plan, splits: &Splits, stages: &mut Stages) -> anyhow::Result<()> {
    let t = stages.start("generating the benchmark splits");
    let mut reused = split(&splits.train, plan.train_scenes, plan.seed)?;
    reused &= split(&splits.val, plan.val_scenes, plan.seed + 1)?;
    reused &= split(&splits.test, plan.test_scenes, plan.seed + 2)?;
    stages.finish("generate", t, reused);
    Ok(())
}

/// Stage: the joint intention points, written to `intention_points.json`; also returns the preset's model config.
fn joint_intention_points(
    plan: &Plan,
    dir: &Path,
    splits: &Splits,
    stages: &mut Stages,
) -> anyhow::Result<(ModelConfig, Vec<[f32; 4]>)> {
    let t = stages.start("joint intention points (k-means over the training endpoints)");
    let model_cfg = TrainConfig::preset(&plan.preset)?.model;
    let train = Dataset::load(&tfrecord_files(std::slice::from_ref(&splits.train))?, &model_cfg)?;
    let unit = model_cfg.intention_unit;
    let pairs = train.endpoint_pairs(unit);
    if pairs.is_empty() {
        bail!("{}: no scene with a target pair to compute intention points from", splits.train.display());
    }
    let points = intention_points(&pairs, plan.n_queries, plan.seed);
    let distance = train.mean_anchor_distance(&points, unit);
    drop(train);
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "k": plan.n_queries, "unit": unit.name(), "mean_distance_m": distance, "points": points
    }))?;
    nashformer_scene::write_atomically(&dir.join("intention_points.json"), |mut f| {
        std::io::Write::write_all(&mut f, text.as_bytes())
    })?;
    eprintln!(
        "  {} points ({}) from {} endpoint pairs, the nearest {:.2} m from a scene's endpoints on average",
        points.len(),
        unit.name(),
        pairs.len(),
        distance.unwrap_or(f64::NAN)
    );
    stages.finish("intention points", t, false);
    Ok((model_cfg, points))
}

/// Stage: trains the utility model into `utility/`, or reuses an earlier run's.
fn utility_stage(plan: &Plan, dir: &Path, splits: &Splits, stages: &mut Stages) -> anyhow::Result<UtilitySummary> {
    let t = stages.start("the utility model (IRL loss on the training split's logged trajectories)");
    let utility_dir = dir.join("utility");
    let summary_path = utility_dir.join("summary.json");
    let (utility, reused) = match std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|t| serde_json::from_str::<UtilitySummary>(&t).ok())
        .filter(|_| utility_dir.join("utility").join("config.json").is_file())
    {
        Some(s) => (s, true),
        None => {
            let job = UtilityJob {
                data: tfrecord_files(std::slice::from_ref(&splits.train))?,
                val: tfrecord_files(std::slice::from_ref(&splits.val))?,
                out: utility_dir.clone(),
                utility: nashformer_game::UtilityConfig::default(),
                steps: plan.utility_steps,
                batch_size: 2048,
                learning_rate: 3e-3,
                seed: plan.seed,
                resume: nashformer_train::checkpoint::latest(&utility_dir).is_some(),
                overwrite: false,
                checkpoint_every: 100,
                max_steps: None,
            };
            let s = train_utility(&job)?;
            let text = serde_json::to_string_pretty(&s)?;
            nashformer_scene::write_atomically(&summary_path, |mut f| {
                std::io::Write::write_all(&mut f, text.as_bytes())
            })?;
            (s, false)
        }
    };
    stages.finish("utility model", t, reused);
    Ok(utility)
}

/// Stages: trains the base and the game-aware predictor into `runs/`; with
/// [`Plan::game_steps`], their shared first steps into `runs/trunk` first, and both
/// branch from it.
fn train_predictors(
    plan: &Plan,
    dir: &Path,
    splits: &Splits,
    points: &[[f32; 4]],
    utility_model: &Path,
    stages: &mut Stages,
) -> anyhow::Result<()> {
    let data = [splits.train.as_path(), splits.val.as_path()];
    let steps = plan.predictor_steps;
    for seed in 0..plan.seeds {
        let of_seed = match plan.seeds {
            1 => String::new(),
            n => format!(", seed {} of {n}", seed + 1),
        };
        let config = |gamma: f64| -> anyhow::Result<TrainConfig> {
            let mut cfg = predictor_config(plan, points, utility_model, gamma)?;
            cfg.seed = plan.seed + seed as u64;
            Ok(cfg)
        };
        let trunk = run_dir(dir, "trunk", seed);
        if let Some(at) = plan.branch_step() {
            let what = format!("the predictors' shared first {at} steps (gamma = 0){of_seed}");
            let t = stages.start(&what);
            let reused = train_predictor(config(0.0)?, data, &trunk, at)?;
            stages.finish(&format!("train {}", run_name("trunk", seed)), t, reused);
        }
        for (name, gamma) in [("base", 0.0), ("game", plan.gamma)] {
            let mut what = match gamma > 0.0 {
                true => format!("the game-aware predictor (gamma = {gamma})"),
                false => "the base predictor (gamma = 0)".to_string(),
            };
            if let Some(game_steps) = plan.game_steps {
                what += &format!(", its last {game_steps} steps");
            }
            let t = stages.start(&(what + &of_seed));
            let (cfg, out) = (config(gamma)?, run_dir(dir, name, seed));
            if plan.game_steps.is_some() && checkpoint::latest(&out).is_none() {
                checkpoint::branch(&trunk, &out, &cfg)?;
            }
            let reused = train_predictor(cfg, data, &out, steps)?;
            stages.finish(&format!("train {}", run_name(name, seed)), t, reused);
        }
    }
    Ok(())
}

/// A predictor's run name: `base`, `game` for the first seed, `base-seed2`, ... after it.
fn run_name(model: &str, seed: usize) -> String {
    match seed {
        0 => model.to_string(),
        s => format!("{model}-seed{}", s + 1),
    }
}

/// A predictor's run directory (see [`run_name`]).
fn run_dir(dir: &Path, model: &str, seed: usize) -> PathBuf {
    dir.join("runs").join(run_name(model, seed))
}

/// Both models' evaluation on the test split: the split, per model its report and its kept
/// scenes (the first seed's), and per further seed both models' reports.
type Evaluated = (Dataset, Vec<EvalReport>, Vec<Vec<SceneDetail>>, Vec<Vec<EvalReport>>);

/// Stage: evaluates both predictors on the test split.
fn evaluate_models(
    plan: &Plan,
    dir: &Path,
    splits: &Splits,
    model_cfg: &ModelConfig,
    utility_model: &Path,
    stages: &mut Stages,
) -> anyhow::Result<Evaluated> {
    let t = stages.start(if plan.seeds > 1 {
        "evaluating every predictor on the test split"
    } else {
        "evaluating both predictors on the test split"
    });
    let device = Device::Cpu;
    let test = Dataset::load(&tfrecord_files(std::slice::from_ref(&splits.test))?, model_cfg)?;
    let labels = BenchmarkLabels::find(std::slice::from_ref(&splits.test))?;
    let game_cfg = GameConfig {
        utility: utility_model.to_path_buf(),
        gamma: 0.0,
        bandwidth: plan.bandwidth,
        rho: plan.rho,
        scale: plan.scale,
        kernel: Default::default(),
        min_mass: plan.min_mass,
        score_every: 1,
        candidate_layers: DEFAULT_CANDIDATE_LAYERS,
    };
    let game = GameModule::load(&game_cfg)?;
    let keep: Vec<usize> = (0..test.len().min(40)).collect();
    let (mut reports, mut details, mut seed_reports) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..plan.seeds {
        let mut these = Vec::new();
        for name in MODELS {
            let (model, _, _) = load_trained(&run_dir(dir, name, seed), &device)?;
            let settings = EvalSettings {
                samplers: samplers(),
                batch_size: 16,
                game: Some(&game),
                labels: Some(&labels),
                keep: if seed == 0 { keep.clone() } else { Vec::new() },
                device: device.clone(),
                lane_snap: None,
            };
            let mut progress = Progress::stderr();
            let run = run_name(name, seed);
            let (report, kept) = evaluation::evaluate(&model, &test, &settings, &mut |done, total| {
                progress.update(&format!("  {run}: {done}/{total} scenes"))
            })?;
            progress.finish();
            eprint!("{}", evaluation::table(&report));
            these.push(report);
            if seed == 0 {
                details.push(kept);
            }
        }
        match seed {
            0 => reports = these,
            _ => seed_reports.push(these),
        }
    }
    stages.finish("evaluate", t, false);
    Ok((test, reports, details, seed_reports))
}

/// Runs every stage of the study in `dir`; returns the results and writes the report.
pub fn run(plan: &Plan, dir: &Path) -> anyhow::Result<PathBuf> {
    plan.check()?;
    let started = Instant::now();
    save_plan(plan, dir)?;
    let per_seed = if plan.game_steps.is_some() { 3 } else { 2 };
    let mut stages = Stages { times: Vec::new(), n: 6 + per_seed * plan.seeds, done: 0 };
    let data = dir.join("data");
    let splits = Splits { train: data.join("train"), val: data.join("val"), test: data.join("test") };

    generate_splits(plan, &splits, &mut stages)?;
    let (model_cfg, points) = joint_intention_points(plan, dir, &splits, &mut stages)?;
    let utility = utility_stage(plan, dir, &splits, &mut stages)?;
    let utility_model = dir.join("utility").join("utility");
    train_predictors(plan, dir, &splits, &points, &utility_model, &mut stages)?;
    let (test, reports, details, seed_reports) =
        evaluate_models(plan, dir, &splits, &model_cfg, &utility_model, &mut stages)?;

    let t = stages.start(
        "the baselines on the test split (lane templates fitted on the training split) and the benchmark's ceiling",
    );
    let test_split = (plan.seed + 2, plan.test_scenes);
    let baselines = baselines::run(&splits.train, &test, test_split, &dir.join(baselines::TEMPLATES_FILE))?;
    stages.finish("baselines", t, false);

    let t = stages.start("the report and pictures");
    let mut results = StudyResults {
        plan: plan.clone(),
        dir: dir.to_path_buf(),
        utility,
        reports,
        seed_reports,
        details,
        baselines,
        test,
        times: Vec::new(),
        total_seconds: 0.0,
    };
    let pictures = figures::draw_all(&results)?;
    stages.finish("report", t, false);
    results.times = stages.times;
    results.total_seconds = started.elapsed().as_secs_f64();
    let path = report::write(&results, &pictures)?;
    Ok(path)
}
