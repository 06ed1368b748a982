//! A bird's-eye picture of one scenario: the map, every agent's history (solid) and
//! future (dashed), boxes at the current step, the target pair highlighted, a scale bar.

use std::path::Path;

use anyhow::anyhow;
use nashformer_scene::{target_pair, MapFeatureKind, ObjectState, Point3, Scenario};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::Pos;

use super::canvas::{fonts_available, Canvas, FONT, SUPERSAMPLE};
use super::style::*;

/// Joint samples to draw over the scene, coloured by their equilibrium (LNE) label.
#[derive(Debug, Clone, Default)]
pub struct SampleOverlay {
    /// Each sample's agents' paths, world frame: `[K][I][T]`.
    pub samples: Vec<Vec<Vec<[f32; 2]>>>,
    /// Each sample's mode index, `[K]`.
    pub labels: Vec<usize>,
    /// Each mode's agents' paths: `[M][I][T]`.
    pub modes: Vec<Vec<Vec<[f32; 2]>>>,
    /// Each mode's colour label, `[M]` (by default, when empty, its index).
    pub mode_labels: Vec<usize>,
    /// A line under the picture's title (e.g. the sampling method).
    pub caption: Option<String>,
}

/// A colour per equilibrium label.
const LABEL_COLORS: [RGBColor; 8] = [
    RGBColor(0, 128, 128),
    RGBColor(128, 0, 32),
    RGBColor(230, 140, 0),
    RGBColor(90, 60, 170),
    RGBColor(40, 150, 40),
    RGBColor(200, 60, 150),
    RGBColor(100, 100, 100),
    RGBColor(20, 90, 200),
];

/// How to draw.
#[derive(Debug, Clone, Copy)]
pub struct PlotOptions {
    /// Picture width in pixels.
    pub width: u32,
    /// Metres of context around the target pair's trajectories.
    pub margin: f64,
}

/// What was drawn.
#[derive(Debug, Clone, Copy)]
pub struct Drawn {
    /// Whether text labels were drawn (a font was found).
    pub labels: bool,
}

/// World metres to supersampled pixels: x right, y up.
#[derive(Debug, Clone, Copy)]
struct View {
    min_x: f64,
    max_y: f64,
    px_per_m: f64,
    width_m: f64,
    height_m: f64,
}

impl View {
    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        (((x - self.min_x) * self.px_per_m).round() as i32, ((self.max_y - y) * self.px_per_m).round() as i32)
    }

    fn contains(&self, p: &Point3, slack: f64) -> bool {
        p.x >= self.min_x - slack
            && p.x <= self.min_x + self.width_m + slack
            && p.y <= self.max_y + slack
            && p.y >= self.max_y - self.height_m - slack
    }
}

const MIN_EXTENT_M: f64 = 60.0;
const MAX_ASPECT: f64 = 1.6;

/// Draws `scenario` to a PNG at `path`, with joint samples over it (thin, by label) and
/// their modes (thick) when an overlay is given.
pub fn render_scenario_with(
    scenario: &Scenario,
    options: &PlotOptions,
    overlay: Option<&SampleOverlay>,
    path: &Path,
) -> anyhow::Result<Drawn> {
    let pair = target_pair(scenario).ok();
    let view = choose_view(scenario, pair, options)?;
    let height = ((f64::from(options.width) * view.height_m / view.width_m).round() as u32).max(100);
    let mut canvas = Canvas::new(options.width, height);
    let labels = fonts_available();
    let s = f64::from(SUPERSAMPLE);
    canvas.draw(|root| {
        root.fill(&BACKGROUND).map_err(|e| anyhow!("{e}"))?;
        draw_grid(root, &view)?;
        draw_map(root, scenario, &view)?;
        draw_agents(root, scenario, pair, &view, labels)?;
        if let Some(o) = overlay {
            draw_overlay(root, o, &view)?;
        }
        if labels {
            draw_annotations(root, scenario, pair, &view, s, overlay.and_then(|o| o.caption.as_deref()))?;
        }
        draw_scale_bar(root, &view, labels, s)?;
        Ok(())
    })?;
    canvas.save_png(path)?;
    Ok(Drawn { labels })
}

/// The area to draw: the target pair's whole trajectories plus a margin (or every agent
/// at the current step when there is no pair), at least 60 m, aspect at most 1.6.
fn choose_view(scenario: &Scenario, pair: Option<[usize; 2]>, options: &PlotOptions) -> anyhow::Result<View> {
    let now = scenario.current_time_index;
    let states: Vec<&ObjectState> = match pair {
        Some(p) => p.iter().flat_map(|&i| scenario.tracks[i].states.iter()).filter(|s| s.valid).collect(),
        None => scenario.tracks.iter().filter_map(|t| t.states.get(now)).filter(|s| s.valid).collect(),
    };
    if states.is_empty() {
        return Err(anyhow!(
            "scenario {} has no agent observed at the current step to centre the picture on",
            scenario.id
        ));
    }
    let (mut min_x, mut max_x, mut min_y, mut max_y) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in states {
        min_x = min_x.min(s.x);
        max_x = max_x.max(s.x);
        min_y = min_y.min(s.y);
        max_y = max_y.max(s.y);
    }
    let (cx, cy) = ((min_x + max_x) / 2.0, (min_y + max_y) / 2.0);
    let mut w = (max_x - min_x + 2.0 * options.margin).max(MIN_EXTENT_M);
    let mut h = (max_y - min_y + 2.0 * options.margin).max(MIN_EXTENT_M);
    w = w.max(h / MAX_ASPECT);
    h = h.max(w / MAX_ASPECT);
    let px_per_m = f64::from(options.width * SUPERSAMPLE) / w;
    Ok(View { min_x: cx - w / 2.0, max_y: cy + h / 2.0, px_per_m, width_m: w, height_m: h })
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

fn stroke(color: RGBColor, width_px: f64) -> ShapeStyle {
    ShapeStyle {
        color: color.to_rgba(),
        filled: false,
        stroke_width: (width_px * f64::from(SUPERSAMPLE)).round().max(1.0) as u32,
    }
}

/// A 10 m grid, aligned to world multiples of 10 m.
fn draw_grid(root: &Area, view: &View) -> anyhow::Result<()> {
    let step = 10.0;
    let style = stroke(GRID, 1.0);
    let (w, h) = (view.width_m, view.height_m);
    let mut x = (view.min_x / step).ceil() * step;
    while x <= view.min_x + w {
        root.draw(&PathElement::new(vec![view.px(x, view.max_y), view.px(x, view.max_y - h)], style))
            .map_err(plot_err)?;
        x += step;
    }
    let mut y = ((view.max_y - h) / step).ceil() * step;
    while y <= view.max_y {
        root.draw(&PathElement::new(vec![view.px(view.min_x, y), view.px(view.min_x + w, y)], style))
            .map_err(plot_err)?;
        y += step;
    }
    Ok(())
}

fn polyline_px(view: &View, points: &[Point3]) -> Vec<(i32, i32)> {
    points.iter().map(|p| view.px(p.x, p.y)).collect()
}

fn draw_map(root: &Area, scenario: &Scenario, view: &View) -> anyhow::Result<()> {
    let visible = |points: &[Point3]| points.iter().any(|p| view.contains(p, 20.0));
    // Polygons first, then lanes, lines, edges on top.
    for f in &scenario.map_features {
        let (fill, edge) = match &f.kind {
            MapFeatureKind::Crosswalk(_) => (CROSSWALK, CROSSWALK_EDGE),
            MapFeatureKind::SpeedBump(_) => (SPEED_BUMP, SPEED_BUMP),
            MapFeatureKind::Driveway(_) => (DRIVEWAY, CROSSWALK_EDGE),
            _ => continue,
        };
        let points = f.kind.points();
        if points.len() < 3 || !visible(points) {
            continue;
        }
        let px = polyline_px(view, points);
        root.draw(&Polygon::new(px.clone(), fill.filled())).map_err(plot_err)?;
        let mut closed = px;
        closed.push(closed[0]);
        root.draw(&PathElement::new(closed, stroke(edge, 1.0))).map_err(plot_err)?;
    }
    for pass in 0..3 {
        for f in &scenario.map_features {
            let points = f.kind.points();
            if points.len() < 2 || !visible(points) {
                continue;
            }
            let px = polyline_px(view, points);
            match (&f.kind, pass) {
                (MapFeatureKind::Lane(_), 0) => {
                    root.draw(&PathElement::new(px, stroke(LANE, 1.0))).map_err(plot_err)?;
                }
                (MapFeatureKind::RoadLine(l), 1) => {
                    let color = if is_yellow_line(l.line_type) { LINE_YELLOW } else { LINE_WHITE };
                    if is_broken_line(l.line_type) {
                        let s = SUPERSAMPLE as i32;
                        root.draw(&DashedPathElement::new(px, 6 * s, 5 * s, stroke(color, 1.2))).map_err(plot_err)?;
                    } else {
                        root.draw(&PathElement::new(px, stroke(color, 1.2))).map_err(plot_err)?;
                    }
                }
                (MapFeatureKind::RoadEdge(_), 2) => {
                    root.draw(&PathElement::new(px, stroke(ROAD_EDGE, 1.8))).map_err(plot_err)?;
                }
                _ => {}
            }
        }
    }
    let s = SUPERSAMPLE as i32;
    for f in &scenario.map_features {
        if let MapFeatureKind::StopSign(sign) = &f.kind {
            if view.contains(&sign.position, 0.0) {
                let at = view.px(sign.position.x, sign.position.y);
                root.draw(&Circle::new(at, 5 * s, STOP_SIGN.filled())).map_err(plot_err)?;
                root.draw(&Circle::new(at, 5 * s, stroke(WHITE, 1.0))).map_err(plot_err)?;
            }
        }
    }
    if let Some(signals) = scenario.dynamic_map_states.get(scenario.current_time_index) {
        for light in &signals.lane_states {
            if view.contains(&light.stop_point, 0.0) {
                let at = view.px(light.stop_point.x, light.stop_point.y);
                root.draw(&Circle::new(at, 4 * s, signal_color(light.state).filled())).map_err(plot_err)?;
                root.draw(&Circle::new(at, 4 * s, stroke(OUTLINE, 0.6))).map_err(plot_err)?;
            }
        }
    }
    Ok(())
}

fn draw_overlay(root: &Area, overlay: &SampleOverlay, view: &View) -> anyhow::Result<()> {
    let path =
        |p: &[[f32; 2]]| -> Vec<(i32, i32)> { p.iter().map(|q| view.px(f64::from(q[0]), f64::from(q[1]))).collect() };
    for (sample, &label) in overlay.samples.iter().zip(&overlay.labels) {
        let color = lighten(LABEL_COLORS[label % LABEL_COLORS.len()], 0.35);
        for agent in sample {
            root.draw(&PathElement::new(path(agent), stroke(color, 1.0))).map_err(plot_err)?;
        }
    }
    for (m, mode) in overlay.modes.iter().enumerate() {
        let label = overlay.mode_labels.get(m).copied().unwrap_or(m);
        let color = LABEL_COLORS[label % LABEL_COLORS.len()];
        for agent in mode {
            root.draw(&PathElement::new(path(agent), stroke(color, 3.2))).map_err(plot_err)?;
            if let Some(end) = agent.last() {
                let at = view.px(f64::from(end[0]), f64::from(end[1]));
                root.draw(&Circle::new(at, 5 * SUPERSAMPLE as i32, color.filled())).map_err(plot_err)?;
            }
        }
    }
    Ok(())
}

/// The corners of an agent's box.
fn box_corners(view: &View, s: &ObjectState) -> Vec<(i32, i32)> {
    let (sin, cos) = f64::from(s.heading).sin_cos();
    let (hl, hw) = (f64::from(s.length.max(0.3)) / 2.0, f64::from(s.width.max(0.3)) / 2.0);
    [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)]
        .iter()
        .map(|&(a, b)| view.px(s.x + a * cos - b * sin, s.y + a * sin + b * cos))
        .collect()
}

fn draw_agents(
    root: &Area,
    scenario: &Scenario,
    pair: Option<[usize; 2]>,
    view: &View,
    _labels: bool,
) -> anyhow::Result<()> {
    let now = scenario.current_time_index;
    let s = SUPERSAMPLE as i32;
    let target_slot = |i: usize| pair.and_then(|p| p.iter().position(|&t| t == i));
    // Context agents below, targets on top.
    let mut order: Vec<usize> = (0..scenario.tracks.len()).collect();
    order.sort_by_key(|&i| target_slot(i).is_some());
    for i in order {
        let track = &scenario.tracks[i];
        let slot = target_slot(i);
        let color = slot.map_or(agent_color(track.object_type), |k| TARGETS[k]);
        let (history_w, future_w) = if slot.is_some() { (2.6, 2.2) } else { (1.2, 1.0) };
        let runs = |range: std::ops::Range<usize>| -> Vec<Vec<(i32, i32)>> {
            let mut out = vec![Vec::new()];
            for st in &track.states[range] {
                if st.valid {
                    out.last_mut().expect("one run").push(view.px(st.x, st.y));
                } else if !out.last().expect("one run").is_empty() {
                    out.push(Vec::new());
                }
            }
            out.retain(|r| r.len() > 1);
            out
        };
        let future_color = if slot.is_some() { color } else { lighten(color, 0.45) };
        for run in runs(now.min(track.states.len())..track.states.len()) {
            root.draw(&DashedPathElement::new(run, 5 * s, 4 * s, stroke(future_color, future_w))).map_err(plot_err)?;
        }
        for run in runs(0..(now + 1).min(track.states.len())) {
            root.draw(&PathElement::new(run, stroke(color, history_w))).map_err(plot_err)?;
        }
        if slot.is_some() {
            // Dots every second along the future.
            for st in track.states.iter().skip(now + 10).step_by(10).filter(|st| st.valid) {
                root.draw(&Circle::new(view.px(st.x, st.y), 3 * s, color.filled())).map_err(plot_err)?;
            }
        }
        if let Some(st) = track.states.get(now).filter(|st| st.valid) {
            let corners = box_corners(view, st);
            let fill = if slot.is_some() { color.filled() } else { color.mix(0.85).filled() };
            root.draw(&Polygon::new(corners.clone(), fill)).map_err(plot_err)?;
            let mut closed = corners;
            closed.push(closed[0]);
            let outline = if scenario.sdc_track_index == Some(i) { stroke(SDC, 2.0) } else { stroke(OUTLINE, 0.8) };
            root.draw(&PathElement::new(closed, outline)).map_err(plot_err)?;
        }
    }
    Ok(())
}

fn text_style(size_px: f64, color: RGBColor) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, size_px * f64::from(SUPERSAMPLE)).into_font(),
        color: color.to_backend_color(),
        pos: Pos::default(),
    }
}

/// Title, target labels and a legend.
fn draw_annotations(
    root: &Area,
    scenario: &Scenario,
    pair: Option<[usize; 2]>,
    view: &View,
    s: f64,
    caption: Option<&str>,
) -> anyhow::Result<()> {
    let now = scenario.current_time_index;
    let t_now =
        scenario.timestamps.get(now).copied().unwrap_or(0.0) - scenario.timestamps.first().copied().unwrap_or(0.0);
    let title = format!("scenario {}   t = {:.1} s (step {} of {})", scenario.id, t_now, now, scenario.n_steps());
    let pad = (12.0 * s) as i32;
    root.draw(&Text::new(title, (pad, pad), text_style(17.0, TEXT))).map_err(plot_err)?;
    if let Some(caption) = caption {
        root.draw(&Text::new(caption.to_string(), (pad, pad + (24.0 * s) as i32), text_style(17.0, TEXT)))
            .map_err(plot_err)?;
    }
    if let Some(p) = pair {
        for (k, &i) in p.iter().enumerate() {
            if let Some(st) = scenario.tracks[i].states.get(now).filter(|st| st.valid) {
                let (x, y) = view.px(st.x, st.y);
                let label = format!("{} (id {})", ["A", "B"][k], scenario.tracks[i].id);
                root.draw(&Text::new(
                    label,
                    (x + (8.0 * s) as i32, y - (22.0 * s) as i32),
                    text_style(15.0, TARGETS[k]),
                ))
                .map_err(plot_err)?;
            }
        }
    }
    // Legend, top right.
    let (w, _) = root.dim_in_pixel();
    let x0 = w as i32 - (230.0 * s) as i32;
    let mut y = pad;
    let line_h = (20.0 * s) as i32;
    let sample = (28.0 * s) as i32;
    let entries: [(&str, RGBColor, bool); 6] = [
        ("target A", TARGETS[0], false),
        ("target B", TARGETS[1], false),
        ("vehicle", agent_color(nashformer_scene::ObjectType::Vehicle), false),
        ("pedestrian", agent_color(nashformer_scene::ObjectType::Pedestrian), false),
        ("cyclist", agent_color(nashformer_scene::ObjectType::Cyclist), false),
        ("history / future", TEXT, true),
    ];
    root.draw(&Rectangle::new(
        [(x0 - (10.0 * s) as i32, y - (6.0 * s) as i32), (w as i32 - pad, y + line_h * 6)],
        ShapeStyle { color: WHITE.mix(0.9), filled: true, stroke_width: 0 },
    ))
    .map_err(plot_err)?;
    for (label, color, dashed) in entries {
        let mid = y + line_h / 2;
        if dashed {
            root.draw(&PathElement::new(vec![(x0, mid), (x0 + sample / 2 - 2, mid)], stroke(color, 2.0)))
                .map_err(plot_err)?;
            root.draw(&DashedPathElement::new(
                vec![(x0 + sample / 2 + 2, mid), (x0 + sample, mid)],
                (4.0 * s) as i32,
                (3.0 * s) as i32,
                stroke(color, 2.0),
            ))
            .map_err(plot_err)?;
        } else {
            root.draw(&Rectangle::new(
                [(x0, mid - (5.0 * s) as i32), (x0 + sample, mid + (5.0 * s) as i32)],
                color.filled(),
            ))
            .map_err(plot_err)?;
        }
        root.draw(&Text::new(label, (x0 + sample + (8.0 * s) as i32, mid - (8.0 * s) as i32), text_style(14.0, TEXT)))
            .map_err(plot_err)?;
        y += line_h;
    }
    Ok(())
}

/// A scale bar in the bottom-left corner: the round length nearest a fifth of the width.
fn draw_scale_bar(root: &Area, view: &View, labels: bool, s: f64) -> anyhow::Result<()> {
    let target = view.width_m / 5.0;
    let length = [5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 500.0]
        .into_iter()
        .min_by(|a: &f64, b: &f64| (a - target).abs().total_cmp(&(b - target).abs()))
        .expect("candidates");
    let (_, h) = root.dim_in_pixel();
    let pad = (20.0 * s) as i32;
    let x0 = pad;
    let y0 = h as i32 - pad;
    let x1 = x0 + (length * view.px_per_m).round() as i32;
    let tick = (6.0 * s) as i32;
    let style = stroke(TEXT, 2.0);
    root.draw(&PathElement::new(vec![(x0, y0), (x1, y0)], style)).map_err(plot_err)?;
    root.draw(&PathElement::new(vec![(x0, y0 - tick), (x0, y0 + tick)], style)).map_err(plot_err)?;
    root.draw(&PathElement::new(vec![(x1, y0 - tick), (x1, y0 + tick)], style)).map_err(plot_err)?;
    if labels {
        let label = format!("{length:.0} m   (grid 10 m)");
        root.draw(&Text::new(label, (x0, y0 - (26.0 * s) as i32), text_style(14.0, TEXT))).map_err(plot_err)?;
    }
    Ok(())
}
