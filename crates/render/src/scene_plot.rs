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
    /// Each mode's equilibrium label, `[M]` (by default, when empty, its index).
    pub mode_labels: Vec<usize>,
    /// Each mode's probability, `[M]`, written in the legend (none when empty).
    pub mode_weights: Vec<f32>,
    /// A line under the picture's title (e.g. the sampling method).
    pub caption: Option<String>,
}

/// Equilibrium colours, given to the chosen modes' equilibria in order of first rank:
/// none of them is a target's red or blue, a signal's red, yellow or green, or a cyclist's
/// orange.
const LABEL_COLORS: [RGBColor; 8] = [
    RGBColor(0, 128, 128),
    RGBColor(118, 62, 172),
    RGBColor(204, 51, 153),
    RGBColor(140, 86, 45),
    RGBColor(96, 110, 20),
    RGBColor(70, 70, 70),
    RGBColor(64, 190, 200),
    RGBColor(236, 140, 190),
];

/// Samples whose equilibrium no chosen mode has.
const UNCHOSEN: RGBColor = RGBColor(150, 150, 150);

/// How to draw.
#[derive(Debug, Clone, Copy)]
pub struct PlotOptions {
    /// Picture width in pixels.
    pub width: u32,
    /// Metres of context around the target pair's trajectories.
    pub margin: f64,
    /// Add an enlarged inset of the area where the targets' paths meet (when they meet
    /// inside the picture and the inset enlarges it at least twice).
    pub inset: bool,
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

/// Draws `scenario` to a PNG at `path`, with joint samples over it (faint, by
/// equilibrium) and the chosen modes (thick, ranked) when an overlay is given.
pub fn render_scenario_with(
    scenario: &Scenario,
    options: &PlotOptions,
    overlay: Option<&SampleOverlay>,
    path: &Path,
) -> anyhow::Result<Drawn> {
    let pair = target_pair(scenario).ok();
    let view = choose_view(scenario, pair, options)?;
    let labels = fonts_available();
    let colors = overlay.map(equilibrium_colors).unwrap_or_default();
    let entries = if labels { legend_entries(scenario, pair, &view, overlay, &colors) } else { Vec::new() };
    // The legend has a column of its own right of the map, so that it hides nothing.
    let legend_w = if labels { crate::legend::WIDTH + 16 } else { 0 };
    let map_h = ((f64::from(options.width) * view.height_m / view.width_m).round() as u32).max(100);
    let height = map_h.max(crate::legend::height(entries.len()) + 16);
    let mut canvas = Canvas::new(options.width + legend_w, height);
    let s = f64::from(SUPERSAMPLE);
    canvas.draw(|root| draw_scene(root, scenario, pair, &view, overlay, &colors, labels))?;
    let inset = if options.inset { inset_view(scenario, pair, &view, options.width, map_h) } else { None };
    if let Some(Inset { view: inner, at: (x, y), size: (w, h) }) = inset {
        let mut small = Canvas::new(w, h);
        small.draw(|root| draw_scene(root, scenario, pair, &inner, overlay, &colors, labels))?;
        canvas.paste(&small, x, y);
    }
    canvas.draw(|root| {
        let px = |v: u32| (v * SUPERSAMPLE) as i32;
        if let Some(Inset { view: inner, at: (x, y), size: (w, h) }) = inset {
            let framed = [(px(x), px(y)), (px(x + w), px(y + h))];
            root.draw(&Rectangle::new(framed, stroke(OUTLINE, 1.5))).map_err(plot_err)?;
            let a = view.px(inner.min_x, inner.max_y);
            let b = view.px(inner.min_x + inner.width_m, inner.max_y - inner.height_m);
            root.draw(&Rectangle::new([a, b], stroke(OUTLINE, 1.0))).map_err(plot_err)?;
            if labels {
                let zoom = format!("enlarged {:.1}x", inner.px_per_m / view.px_per_m);
                let at = (px(x) + (8.0 * s) as i32, px(y) + (6.0 * s) as i32);
                root.draw(&Text::new(zoom, at, text_style(13.0, TEXT))).map_err(plot_err)?;
            }
        }
        // Below the map (when the legend is taller) and the legend's column: blank.
        let (full_w, full_h) = (px(options.width + legend_w), px(height));
        root.draw(&Rectangle::new([(0, px(map_h)), (full_w, full_h)], WHITE.filled())).map_err(plot_err)?;
        root.draw(&Rectangle::new([(px(options.width), 0), (full_w, full_h)], WHITE.filled())).map_err(plot_err)?;
        root.draw(&PathElement::new(
            vec![(px(options.width), 0), (px(options.width), px(map_h))],
            stroke(OUTLINE, 1.0),
        ))
        .map_err(plot_err)?;
        if labels {
            draw_title(root, scenario, pair, s, overlay.and_then(|o| o.caption.as_deref()))?;
            let at = (options.width + 8, 8);
            crate::legend::draw_legend(root, &entries, at)?;
        }
        draw_scale_bar(root, &view, map_h, labels, s)
    })?;
    canvas.save_png(path)?;
    Ok(Drawn { labels })
}

/// The map, agents, overlay and in-picture labels of one view.
fn draw_scene(
    root: &Area,
    scenario: &Scenario,
    pair: Option<[usize; 2]>,
    view: &View,
    overlay: Option<&SampleOverlay>,
    colors: &[(usize, RGBColor)],
    labels: bool,
) -> anyhow::Result<()> {
    root.fill(&BACKGROUND).map_err(|e| anyhow!("{e}"))?;
    draw_grid(root, view)?;
    draw_map(root, scenario, view)?;
    draw_agents(root, scenario, pair, view, labels)?;
    if let Some(o) = overlay {
        draw_overlay(root, o, colors, view)?;
    }
    if labels {
        draw_target_labels(root, scenario, pair, view)?;
        if let Some(o) = overlay {
            draw_ranks(root, o, colors, view)?;
        }
    }
    Ok(())
}

/// The chosen modes' equilibria with their colours, in order of their first mode's rank.
fn equilibrium_colors(overlay: &SampleOverlay) -> Vec<(usize, RGBColor)> {
    let mut out: Vec<(usize, RGBColor)> = Vec::new();
    for m in 0..overlay.modes.len() {
        let label = overlay.mode_labels.get(m).copied().unwrap_or(m);
        if !out.iter().any(|(l, _)| *l == label) {
            out.push((label, LABEL_COLORS[out.len() % LABEL_COLORS.len()]));
        }
    }
    out
}

fn color_of(colors: &[(usize, RGBColor)], label: usize) -> Option<RGBColor> {
    colors.iter().find(|(l, _)| *l == label).map(|(_, c)| *c)
}

/// An enlarged crop drawn over the picture.
#[derive(Debug, Clone, Copy)]
struct Inset {
    /// What it shows.
    view: View,
    /// Its top-left corner (final pixels).
    at: (u32, u32),
    /// Its size (final pixels).
    size: (u32, u32),
}

/// Where the targets' logged paths come nearest each other, if within 8 m: the inset's
/// centre, placed at the picture's bottom right (45 % of its width). None when the inset
/// would not enlarge at least 1.8 times or would not fit.
fn inset_view(scenario: &Scenario, pair: Option<[usize; 2]>, view: &View, width: u32, height: u32) -> Option<Inset> {
    let [a, b] = pair?;
    // 45 % of the picture's width showing a square 2.5 times smaller than that share of
    // the view, 14 to 30 m on a side.
    let side_m = (view.width_m * 0.45 / 2.5).clamp(14.0, 30.0);
    let valid = |i: usize| scenario.tracks[i].states.iter().filter(|s| s.valid).collect::<Vec<_>>();
    let (pa, pb) = (valid(a), valid(b));
    let mut best: Option<(f64, f64, f64)> = None;
    for p in &pa {
        for q in &pb {
            let d = (p.x - q.x).hypot(p.y - q.y);
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, (p.x + q.x) / 2.0, (p.y + q.y) / 2.0));
            }
        }
    }
    let (d, cx, cy) = best?;
    let side_px = (f64::from(width) * 0.45).round() as u32;
    let px_per_m = f64::from(side_px * SUPERSAMPLE) / side_m;
    if d > 8.0 || px_per_m < 1.8 * view.px_per_m || side_px + 16 > height {
        return None;
    }
    let inner =
        View { min_x: cx - side_m / 2.0, max_y: cy + side_m / 2.0, px_per_m, width_m: side_m, height_m: side_m };
    let at = (width - side_px - 8, height - side_px - 8);
    Some(Inset { view: inner, at, size: (side_px, side_px) })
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

pub(crate) fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

pub(crate) fn stroke(color: RGBColor, width_px: f64) -> ShapeStyle {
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
                // A square, so that a signal's red is not read as a target's or a stop sign's.
                let (x, y) = view.px(light.stop_point.x, light.stop_point.y);
                let corners = [(x - 4 * s, y - 4 * s), (x + 4 * s, y + 4 * s)];
                root.draw(&Rectangle::new(corners, signal_color(light.state).filled())).map_err(plot_err)?;
                root.draw(&Rectangle::new(corners, stroke(OUTLINE, 0.8))).map_err(plot_err)?;
            }
        }
    }
    Ok(())
}

fn draw_overlay(root: &Area, overlay: &SampleOverlay, colors: &[(usize, RGBColor)], view: &View) -> anyhow::Result<()> {
    let path =
        |p: &[[f32; 2]]| -> Vec<(i32, i32)> { p.iter().map(|q| view.px(f64::from(q[0]), f64::from(q[1]))).collect() };
    // Samples first and faint: of a chosen mode's equilibrium in its colour, the rest grey.
    for (sample, &label) in overlay.samples.iter().zip(&overlay.labels) {
        let (color, width) = match color_of(colors, label) {
            Some(c) => (lighten(c, 0.6), 0.9),
            None => (lighten(UNCHOSEN, 0.5), 0.7),
        };
        for agent in sample {
            root.draw(&PathElement::new(path(agent), stroke(color, width))).map_err(plot_err)?;
        }
    }
    for (m, mode) in overlay.modes.iter().enumerate().rev() {
        let label = overlay.mode_labels.get(m).copied().unwrap_or(m);
        let color = color_of(colors, label).unwrap_or(UNCHOSEN);
        for agent in mode {
            root.draw(&PathElement::new(path(agent), stroke(WHITE, 4.6))).map_err(plot_err)?;
            root.draw(&PathElement::new(path(agent), stroke(color, 2.8))).map_err(plot_err)?;
            if let Some(end) = agent.last() {
                let at = view.px(f64::from(end[0]), f64::from(end[1]));
                root.draw(&Circle::new(at, 5 * SUPERSAMPLE as i32, color.filled())).map_err(plot_err)?;
                root.draw(&Circle::new(at, 5 * SUPERSAMPLE as i32, stroke(WHITE, 1.0))).map_err(plot_err)?;
            }
        }
    }
    Ok(())
}

/// Each chosen mode's rank (1 = chosen first) beside its endpoints.
fn draw_ranks(root: &Area, overlay: &SampleOverlay, colors: &[(usize, RGBColor)], view: &View) -> anyhow::Result<()> {
    let s = f64::from(SUPERSAMPLE);
    for (m, mode) in overlay.modes.iter().enumerate() {
        let label = overlay.mode_labels.get(m).copied().unwrap_or(m);
        let color = color_of(colors, label).unwrap_or(UNCHOSEN);
        for agent in mode {
            if let Some(end) = agent.last() {
                let (x, y) = view.px(f64::from(end[0]), f64::from(end[1]));
                let at = (x + (7.0 * s) as i32, y - (7.0 * s) as i32);
                root.draw(&Text::new(format!("{}", m + 1), at, text_style(13.0, color))).map_err(plot_err)?;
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

pub(crate) fn text_style(size_px: f64, color: RGBColor) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, size_px * f64::from(SUPERSAMPLE)).into_font(),
        color: color.to_backend_color(),
        pos: Pos::default(),
    }
}

/// The title (scenario, time, and a note when there is no target pair) and the caption.
fn draw_title(
    root: &Area,
    scenario: &Scenario,
    pair: Option<[usize; 2]>,
    s: f64,
    caption: Option<&str>,
) -> anyhow::Result<()> {
    let now = scenario.current_time_index;
    let t_now =
        scenario.timestamps.get(now).copied().unwrap_or(0.0) - scenario.timestamps.first().copied().unwrap_or(0.0);
    let mut title = format!("scenario {}   t = {:.1} s (step {} of {})", scenario.id, t_now, now, scenario.n_steps());
    if pair.is_none() {
        title += "   (no interactive target pair)";
    }
    let pad = (12.0 * s) as i32;
    root.draw(&Text::new(title, (pad, pad), text_style(17.0, TEXT))).map_err(plot_err)?;
    if let Some(caption) = caption {
        root.draw(&Text::new(caption.to_string(), (pad, pad + (24.0 * s) as i32), text_style(17.0, TEXT)))
            .map_err(plot_err)?;
    }
    Ok(())
}

/// "A (id N)" and "B (id N)" beside the targets' boxes, clear of them: right of the box's
/// rightmost corner, level with its top.
fn draw_target_labels(root: &Area, scenario: &Scenario, pair: Option<[usize; 2]>, view: &View) -> anyhow::Result<()> {
    let Some(p) = pair else { return Ok(()) };
    let s = f64::from(SUPERSAMPLE);
    let now = scenario.current_time_index;
    for (k, &i) in p.iter().enumerate() {
        if let Some(st) = scenario.tracks[i].states.get(now).filter(|st| st.valid) {
            let corners = box_corners(view, st);
            let right = corners.iter().map(|c| c.0).max().unwrap_or(0);
            let top = corners.iter().map(|c| c.1).min().unwrap_or(0);
            let label = format!("{} (id {})", ["A", "B"][k], scenario.tracks[i].id);
            let at = (right + (5.0 * s) as i32, top - (16.0 * s) as i32);
            // A white backing (about 0.6 em per character) keeps it readable over the map.
            let width = (label.chars().count() as f64 * 15.0 * 0.6 * s) as i32;
            let backing =
                [(at.0 - (2.0 * s) as i32, at.1 - (1.0 * s) as i32), (at.0 + width, at.1 + (17.0 * s) as i32)];
            root.draw(&Rectangle::new(backing, WHITE.mix(0.8).filled())).map_err(plot_err)?;
            root.draw(&Text::new(label, at, text_style(15.0, TARGETS[k]))).map_err(plot_err)?;
        }
    }
    Ok(())
}

/// The legend: the targets, the agent types, the SDC, the map kinds and signals that the
/// picture shows, and with an overlay each chosen equilibrium's colour with its modes.
fn legend_entries(
    scenario: &Scenario,
    pair: Option<[usize; 2]>,
    view: &View,
    overlay: Option<&SampleOverlay>,
    colors: &[(usize, RGBColor)],
) -> Vec<crate::legend::Entry> {
    use crate::legend::{Entry, Mark};
    use nashformer_scene::ObjectType as T;
    let now = scenario.current_time_index;
    let mut out = Vec::new();
    if pair.is_some() {
        out.push(Entry::new("target A", Mark::Box(TARGETS[0])));
        out.push(Entry::new("target B", Mark::Box(TARGETS[1])));
    }
    let shown = |i: usize| {
        scenario.tracks[i]
            .states
            .get(now)
            .is_some_and(|st| st.valid && view.contains(&Point3 { x: st.x, y: st.y, z: 0.0 }, 0.0))
    };
    let others: Vec<usize> =
        (0..scenario.tracks.len()).filter(|&i| shown(i) && !pair.is_some_and(|p| p.contains(&i))).collect();
    for (kind, name) in [(T::Vehicle, "vehicle"), (T::Pedestrian, "pedestrian"), (T::Cyclist, "cyclist")] {
        if others.iter().any(|&i| scenario.tracks[i].object_type == kind) {
            out.push(Entry::new(name, Mark::Box(agent_color(kind))));
        }
    }
    if others.iter().any(|&i| matches!(scenario.tracks[i].object_type, T::Other | T::Unset)) {
        out.push(Entry::new("other", Mark::Box(agent_color(T::Other))));
    }
    if scenario.sdc_track_index.is_some_and(shown) {
        out.push(Entry::new("self-driving car (outline)", Mark::Outline(SDC)));
    }
    out.push(Entry::new("history / future", Mark::HistoryFuture(TEXT)));
    let visible = |points: &[Point3]| points.iter().any(|p| view.contains(p, 0.0));
    let has = |f: &dyn Fn(&MapFeatureKind) -> bool| {
        scenario.map_features.iter().any(|m| f(&m.kind) && visible(m.kind.points()))
    };
    if has(&|k| matches!(k, MapFeatureKind::Crosswalk(_))) {
        out.push(Entry::new("crosswalk", Mark::Patch(CROSSWALK, CROSSWALK_EDGE)));
    }
    if has(&|k| matches!(k, MapFeatureKind::SpeedBump(_))) {
        out.push(Entry::new("speed bump", Mark::Patch(SPEED_BUMP, SPEED_BUMP)));
    }
    if has(&|k| matches!(k, MapFeatureKind::StopSign(_))) {
        out.push(Entry::new("stop sign", Mark::Dots(&[STOP_SIGN])));
    }
    let signals = scenario
        .dynamic_map_states
        .get(now)
        .is_some_and(|d| d.lane_states.iter().any(|l| view.contains(&l.stop_point, 0.0)));
    if signals {
        const LIGHTS: [RGBColor; 3] = [RGBColor(220, 40, 40), RGBColor(240, 190, 30), RGBColor(40, 170, 70)];
        out.push(Entry::new("signal: stop / caution / go", Mark::Squares(&LIGHTS)));
    }
    if let Some(o) = overlay {
        const MAX_LISTED: usize = 8;
        for &(label, color) in colors.iter().take(MAX_LISTED) {
            let ranks: Vec<usize> =
                (0..o.modes.len()).filter(|&m| o.mode_labels.get(m).copied().unwrap_or(m) == label).collect();
            let names: Vec<String> = ranks.iter().map(|m| (m + 1).to_string()).collect();
            let p: f32 = ranks.iter().filter_map(|&m| o.mode_weights.get(m)).sum();
            let weight = if o.mode_weights.is_empty() { String::new() } else { format!(", p {p:.2}") };
            out.push(Entry::new(
                format!("equilibrium {label}: mode {}{weight}", names.join(", ")),
                Mark::Line(color, 2.8),
            ));
        }
        if colors.len() > MAX_LISTED {
            out.push(Entry::new(format!("{} more equilibria", colors.len() - MAX_LISTED), Mark::Line(UNCHOSEN, 2.8)));
        }
        if !o.samples.is_empty() {
            out.push(Entry::new("other samples (faint)", Mark::Line(lighten(UNCHOSEN, 0.3), 1.0)));
        }
    }
    out
}

/// A scale bar in the bottom-left corner: the round length nearest a fifth of the width.
fn draw_scale_bar(root: &Area, view: &View, map_h: u32, labels: bool, s: f64) -> anyhow::Result<()> {
    let target = view.width_m / 5.0;
    let length = [5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 500.0]
        .into_iter()
        .min_by(|a: &f64, b: &f64| (a - target).abs().total_cmp(&(b - target).abs()))
        .expect("candidates");
    let h = map_h * SUPERSAMPLE;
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

#[cfg(test)]
mod tests {
    use super::*;
    use nashformer_scene::testdata::synthetic_crossing;

    fn labels_of(entries: &[crate::legend::Entry]) -> Vec<String> {
        entries.iter().map(|e| e.label.clone()).collect()
    }

    #[test]
    fn equilibrium_colours_are_distinct_and_none_is_a_target_or_signal_colour() {
        let overlay =
            SampleOverlay { modes: vec![Vec::new(); 6], mode_labels: vec![3, 2, 2, 5, 0, 0], ..Default::default() };
        let colors = equilibrium_colors(&overlay);
        assert_eq!(colors.iter().map(|c| c.0).collect::<Vec<_>>(), [3, 2, 5, 0], "in order of first rank");
        let taken = [TARGETS[0], TARGETS[1], signal_color(1), signal_color(2), signal_color(3), STOP_SIGN];
        for (i, (_, c)) in colors.iter().enumerate() {
            assert!(!taken.contains(c), "{c:?}");
            assert!(colors[..i].iter().all(|(_, d)| d != c), "{c:?} twice");
        }
    }

    #[test]
    fn the_legend_lists_what_the_picture_shows() {
        let scenario = synthetic_crossing(0);
        let pair = target_pair(&scenario).ok();
        let options = PlotOptions { width: 800, margin: 25.0, inset: false };
        let view = choose_view(&scenario, pair, &options).unwrap();
        let overlay = SampleOverlay {
            samples: vec![vec![vec![[0.0, 0.0], [1.0, 1.0]]; 2]; 3],
            labels: vec![4, 4, 9],
            modes: vec![vec![vec![[0.0, 0.0], [1.0, 1.0]]; 2]; 2],
            mode_labels: vec![4, 9],
            mode_weights: vec![0.5, 0.25],
            caption: None,
        };
        let colors = equilibrium_colors(&overlay);
        let entries = labels_of(&legend_entries(&scenario, pair, &view, Some(&overlay), &colors));
        for want in ["target A", "target B", "vehicle", "pedestrian", "crosswalk", "stop sign", "history / future"] {
            assert!(entries.iter().any(|e| e == want), "{want} in {entries:?}");
        }
        assert!(entries.contains(&"equilibrium 4: mode 1, p 0.50".to_string()), "{entries:?}");
        assert!(entries.contains(&"equilibrium 9: mode 2, p 0.25".to_string()), "{entries:?}");
        // Without an interactive pair there are no targets to name.
        let mut lone = scenario.clone();
        lone.objects_of_interest.clear();
        lone.tracks_to_predict.clear();
        let entries = labels_of(&legend_entries(&lone, None, &view, None, &[]));
        assert!(!entries.iter().any(|e| e.starts_with("target")), "{entries:?}");
    }

    #[test]
    fn an_inset_enlarges_where_the_targets_meet() {
        let scenario = synthetic_crossing(0);
        let pair = target_pair(&scenario).ok();
        let options = PlotOptions { width: 800, margin: 25.0, inset: true };
        let view = choose_view(&scenario, pair, &options).unwrap();
        let inset = inset_view(&scenario, pair, &view, 800, 800).expect("the crossing's paths meet");
        assert!(inset.view.px_per_m >= 1.8 * view.px_per_m);
        assert!(inset.at.0 + inset.size.0 <= 800 && inset.at.1 + inset.size.1 <= 800);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.png");
        let drawn = render_scenario_with(&scenario, &options, None, &path).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&path).unwrap());
        let info = decoder.read_info().unwrap().info().clone();
        let legend = if drawn.labels { crate::legend::WIDTH + 16 } else { 0 };
        assert_eq!(info.width, 800 + legend, "the legend has its own column");
    }
}
