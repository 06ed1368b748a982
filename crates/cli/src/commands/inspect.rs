//! `nashformer inspect PATH... [--json]`: files, directories or patterns.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use nashformer_scene::{ReadOptions, ScenarioReader, ScenarioSummary};

/// Arguments of `inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// TFRecord files (Scenario or tf.Example), directories or quoted patterns, as `--data`.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Print one JSON object per scenario and line instead of text.
    #[arg(long)]
    json: bool,
    /// Skip corrupt records (and say how many) instead of stopping at the first.
    #[arg(long)]
    skip_corrupt: bool,
    /// Reject records longer than this many bytes (checked before reading them).
    #[arg(long, default_value_t = nashformer_scene::tfrecord::DEFAULT_MAX_RECORD_LEN)]
    max_record_len: u64,
}

pub fn run(args: InspectArgs) -> anyhow::Result<ExitCode> {
    match inspect(&args) {
        // A closed pipe (`inspect ... | head`) is the reader's choice, not an error.
        Err(e) if e.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) => {
            Ok(ExitCode::SUCCESS)
        }
        other => other,
    }
}

fn inspect(args: &InspectArgs) -> anyhow::Result<ExitCode> {
    let options = ReadOptions { skip_corrupt: args.skip_corrupt, max_record_len: args.max_record_len };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut failed = false;
    for file in &nashformer_train::data::tfrecord_files(&args.files)? {
        let mut reader = ScenarioReader::open(file, options)?;
        let mut n = 0usize;
        let mut error = None;
        for scenario in reader.by_ref() {
            match scenario {
                Ok(s) => {
                    let summary = ScenarioSummary::of(&s);
                    if args.json {
                        serde_json::to_writer(&mut out, &JsonLine { file, summary: &summary })?;
                        writeln!(out)?;
                    } else {
                        writeln!(out, "{}", describe(&summary))?;
                    }
                    n += 1;
                }
                Err(e) => error = Some(e),
            }
        }
        out.flush()?;
        if reader.n_skipped() > 0 {
            eprintln!(
                "{}: skipped {} corrupt record(s); first: {}",
                file.display(),
                reader.n_skipped(),
                reader.skip_errors()[0]
            );
        }
        if let Some(e) = error {
            eprintln!("error: {e}");
            failed = true;
        } else if !args.json {
            eprintln!("{}: {n} scenario(s)", file.display());
        }
    }
    out.flush()?;
    Ok(if failed { ExitCode::FAILURE } else { ExitCode::SUCCESS })
}

/// One `--json` line: the file it came from, then the summary's keys in their order.
#[derive(serde::Serialize)]
struct JsonLine<'a> {
    file: &'a std::path::Path,
    #[serde(flatten)]
    summary: &'a ScenarioSummary,
}

/// One human-readable line per scenario.
fn describe(s: &ScenarioSummary) -> String {
    let t = &s.track_types;
    let k = &s.map_feature_kinds;
    let sdc = s.sdc_track_index.map_or("none".to_string(), |i| i.to_string());
    format!(
        "{id}  {steps} steps (current {now})  {n} tracks ({v} vehicles, {p} pedestrians, {c} cyclists, {o} other, {u} unset)  \
         {nm} map features ({lane} lanes, {rl} road lines, {re} road edges, {ss} stop signs, {cw} crosswalks, \
         {sb} speed bumps, {dw} driveways)  sdc (track index) {sdc}  predict (track indices) {ttp:?}  interest (track ids) {ooi:?}  \
         traffic lights {tl}",
        id = s.scenario_id,
        steps = s.n_steps,
        now = s.current_time_index,
        n = s.n_tracks,
        v = t.vehicle,
        p = t.pedestrian,
        c = t.cyclist,
        o = t.other,
        u = t.unset,
        nm = s.n_map_features,
        lane = k.lane,
        rl = k.road_line,
        re = k.road_edge,
        ss = k.stop_sign,
        cw = k.crosswalk,
        sb = k.speed_bump,
        dw = k.driveway,
        ttp = s.tracks_to_predict,
        ooi = s.objects_of_interest,
        tl = if s.has_traffic_lights { "yes" } else { "no" },
    )
}
