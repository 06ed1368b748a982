//! The study's pictures: test scenes with the chosen joint modes coloured by equilibrium
//! (NMS beside NES, like the paper's Fig. 1 c/d), coverage and minADE against the number
//! of chosen samples (like its Fig. 5), and the training curves.

use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{sampler_index, samplers, StudyResults, MODELS};
use nashformer_render::{
    draw_charts, render_scenario_with, side_by_side, LineChart, PlotOptions, SampleOverlay, Series, SERIES_COLORS,
};
use nashformer_train::evaluation::SceneDetail;

/// A picture written for the report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Picture {
    /// Path relative to the study directory.
    pub path: String,
    /// What it shows.
    pub caption: String,
}

/// Scenes worth drawing: Mean Shift found several equilibria and NMS and NES chose differently.
fn pick_scenes(details: &[SceneDetail], n: usize) -> Vec<&SceneDetail> {
    let (nms, nes) = (sampler_index("NMS 2.5"), sampler_index("NES 10"));
    let mut picked: Vec<&SceneDetail> =
        details.iter().filter(|d| d.n_equilibria >= 2 && d.chosen[nms] != d.chosen[nes]).take(n).collect();
    for d in details {
        if picked.len() >= n {
            break;
        }
        if !picked.iter().any(|p| p.index == d.index) {
            picked.push(d);
        }
    }
    picked
}

fn scene_panel(
    results: &StudyResults,
    detail: &SceneDetail,
    sampler: usize,
    model: &str,
    path: &Path,
) -> anyhow::Result<()> {
    let chosen = &detail.chosen[sampler];
    let lne = |k: usize| detail.labels[k];
    let distinct = nashformer_metrics::coverage::distinct_labels(&chosen.iter().map(|&k| lne(k)).collect::<Vec<_>>());
    let overlay = SampleOverlay {
        samples: detail.samples.iter().map(|s| s.to_vec()).collect(),
        labels: detail.labels.clone(),
        modes: chosen.iter().map(|&k| detail.samples[k].to_vec()).collect(),
        mode_labels: chosen.iter().map(|&k| lne(k)).collect(),
        mode_weights: chosen.iter().map(|&k| detail.probabilities[k]).collect(),
        caption: Some(format!(
            "{model} + {}: {} chosen cover {distinct} of {} equilibria",
            samplers()[sampler].label(),
            chosen.len(),
            detail.n_equilibria
        )),
    };
    let scenario = &results.test.scenarios[detail.index];
    render_scenario_with(scenario, &PlotOptions { width: 820, margin: 12.0, inset: true }, Some(&overlay), path)?;
    Ok(())
}

fn scenes(results: &StudyResults, dir: &Path) -> anyhow::Result<Vec<Picture>> {
    let game = &results.details[1];
    let (nms, nes) = (sampler_index("NMS 2.5"), sampler_index("NES 10"));
    let mut out = Vec::new();
    for detail in pick_scenes(game, results.plan.n_pictures) {
        let id = &results.test.scenarios[detail.index].id;
        let left = dir.join(format!(".{id}_nms.png"));
        let right = dir.join(format!(".{id}_nes.png"));
        scene_panel(results, detail, nms, "game-aware", &left)?;
        scene_panel(results, detail, nes, "game-aware", &right)?;
        let name = format!("scene_{id}.png");
        side_by_side(&[&left, &right], 16, &dir.join(&name))?;
        let _ = std::fs::remove_file(&left);
        let _ = std::fs::remove_file(&right);
        out.push(Picture {
            path: format!("pictures/{name}"),
            caption: format!(
                "Test scene {id}, game-aware predictor: the 6 joint modes NMS (2.5 m, left) and NES (10 m, right) \
                 choose, thick and coloured by their equilibrium (LNE) label; thin lines are all K samples."
            ),
        });
    }
    Ok(out)
}

fn curves(results: &StudyResults, dir: &Path) -> anyhow::Result<Picture> {
    let rows = [
        ("base", "NMS 2.5", 0, false),
        ("base", "NES 10", 0, true),
        ("game", "NMS 2.5", 1, true),
        ("game", "NES 10", 1, false),
    ];
    let mut modes = Vec::new();
    let mut ade = Vec::new();
    for (color, (model, sampler, m, dashed)) in rows.iter().enumerate() {
        let report = &results.reports[*m].samplers[sampler_index(sampler)];
        let name = format!("{model} + {sampler}");
        let color = SERIES_COLORS[[0, 4, 2, 1][color]];
        let at = |f: &dyn Fn(&nashformer_train::evaluation::CurvePoint) -> Option<f64>| -> Vec<(f64, f64)> {
            report.curve.iter().filter_map(|p| f(p).map(|v| (p.n_samples as f64, v))).collect()
        };
        modes.push(Series { name: name.clone(), color, dashed: *dashed, points: at(&|p| p.n_modes) });
        ade.push(Series { name, color, dashed: *dashed, points: at(&|p| p.min_ade.map(f64::from)) });
    }
    let charts = [
        LineChart {
            title: "equilibria covered".into(),
            x_label: "chosen samples".into(),
            y_label: "N_modes".into(),
            series: modes,
            legend_lower: true,
            y_max: None,
        },
        LineChart {
            title: "accuracy".into(),
            x_label: "chosen samples".into(),
            y_label: "minADE (m)".into(),
            series: ade,
            legend_lower: false,
            y_max: None,
        },
    ];
    let name = "coverage_vs_samples.png";
    draw_charts(&charts, 560, 420, &dir.join(name))?;
    Ok(Picture {
        path: format!("pictures/{name}"),
        caption: "Distinct equilibria among the chosen samples (left) and their minADE (right) as the number of \
                  chosen samples grows, on the test split."
            .into(),
    })
}

/// (step, loss) of logged steps and (step, minADE, KL) of validations, from `metrics.jsonl`.
type Curves = (Vec<(f64, f64)>, Vec<(f64, f64)>, Vec<(f64, f64)>);

fn read_log(path: &Path, gamma: f64) -> anyhow::Result<Curves> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let (mut loss, mut ade, mut kl) = (Vec::new(), Vec::new(), Vec::new());
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else { continue };
        let Some(step) = v["step"].as_f64() else { continue };
        if let Some(l) = v["loss"].as_f64() {
            // The prediction losses only, so that both models read on one scale.
            loss.push((step, l - gamma * v["coverage"].as_f64().unwrap_or(0.0)));
        }
        if let Some(a) = v["validation"]["min_ade"].as_f64() {
            ade.push((step, a));
        }
        if let Some(k) = v["validation"]["coverage_kl"].as_f64() {
            kl.push((step, k));
        }
    }
    Ok((loss, ade, kl))
}

/// A running mean over `window` points, so that noisy per-batch losses read as a trend.
fn smooth(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    (0..points.len())
        .map(|i| {
            let lo = i.saturating_sub(window - 1);
            let slice = &points[lo..=i];
            (points[i].0, slice.iter().map(|p| p.1).sum::<f64>() / slice.len() as f64)
        })
        .collect()
}

fn training(results: &StudyResults, dir: &Path) -> anyhow::Result<Picture> {
    let mut charts = vec![
        LineChart {
            title: "prediction loss (running mean)".into(),
            x_label: "step".into(),
            y_label: "loss".into(),
            series: vec![],
            legend_lower: false,
            y_max: None,
        },
        LineChart {
            title: "validation minADE".into(),
            x_label: "step".into(),
            y_label: "minADE (m)".into(),
            series: vec![],
            legend_lower: false,
            y_max: None,
        },
        LineChart {
            title: "validation KL(q || q*)".into(),
            x_label: "step".into(),
            y_label: "KL".into(),
            series: vec![],
            legend_lower: false,
            y_max: None,
        },
    ];
    for (m, name) in MODELS.iter().enumerate() {
        let gamma = if m == 1 { results.plan.gamma } else { 0.0 };
        let (loss, ade, kl) = read_log(&results.dir.join("runs").join(name).join("metrics.jsonl"), gamma)?;
        let color = SERIES_COLORS[[0, 1][m]];
        let label = if m == 0 {
            "base (gamma = 0)".to_string()
        } else {
            format!("game-aware (gamma = {})", results.plan.gamma)
        };
        // The first steps' losses are a hundred times the rest: show the tail.
        let mut tail: Vec<f64> = loss.iter().skip(loss.len() / 2).map(|p| p.1).collect();
        tail.sort_by(f64::total_cmp);
        if let Some(&median) = tail.get(tail.len() / 2) {
            let cap = 4.0 * median.abs().max(1e-3);
            charts[0].y_max = Some(charts[0].y_max.map_or(cap, |c: f64| c.max(cap)));
        }
        // Branched predictors share their first steps: the game-aware line dashed over the base's.
        let dashed = m == 1 && results.plan.game_steps.is_some();
        for (chart, points) in charts.iter_mut().zip([smooth(&loss, 10), ade, kl]) {
            chart.series.push(Series { name: label.clone(), color, dashed, points });
        }
    }
    let shared = match (results.plan.game_steps, results.plan.branch_step()) {
        (Some(g), Some(at)) => format!(
            " The two share their first {at} steps (the game-aware predictor's line dashed); the coverage loss acts \
             in the last {g}."
        ),
        _ => String::new(),
    };
    let name = "training_curves.png";
    draw_charts(&charts, 500, 400, &dir.join(name))?;
    Ok(Picture {
        path: format!("pictures/{name}"),
        caption: format!(
            "Training loss without the coverage term (NLL, classification, velocity), validation minADE \
             and validation coverage KL of both predictors.{shared}"
        ),
    })
}

/// Draws every picture into `DIR/pictures/`.
pub fn draw_all(results: &StudyResults) -> anyhow::Result<Vec<Picture>> {
    let dir: PathBuf = results.dir.join("pictures");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut pictures = scenes(results, &dir)?;
    pictures.push(curves(results, &dir)?);
    pictures.push(training(results, &dir)?);
    Ok(pictures)
}
