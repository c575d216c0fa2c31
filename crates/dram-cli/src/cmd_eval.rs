//! `dram eval`: a model's forecasts against held-out sessions: APE per joint
//! group and PCK (autoregressive, the paper's setting, and teacher-forced),
//! `mean(delta)` statistics, drift against holding the last pose, and the
//! reaction score on sessions with ground-truth events.

use crate::cmd_forecast::{fit_ratio, load_model};
use crate::sessions::{EvalSessions, Opened, Session, open_all};
use dram_eval::{
    ClockedForecaster, DriftOptions, DriftReport, EvalMode, EvalOptions, EvalReport, Forecaster, ModelForecaster,
    ReactionOptions, ReactionReport, drift, evaluate, plan_probes, reaction_score,
};
use dram_model::Model;
use std::path::Path;

/// Everything `dram eval` measures for one model.
pub(crate) struct FullEval {
    pub(crate) eval: EvalReport,
    pub(crate) drift: Option<DriftReport>,
    pub(crate) reaction: Option<ReactionReport>,
}

/// The sessions to evaluate on: of each path, its dataset's test split when
/// it has one (`--all` for every session), else all of its sessions (a
/// directory of sessions without a split, given beside a dataset, was
/// dropped whole). Opened, not read: the evaluation reads a session, a
/// window or a clip at a time.
pub(crate) fn eval_sessions(paths: &[std::path::PathBuf], all: bool) -> Result<Vec<Opened>, String> {
    let mut s = Vec::new();
    for p in paths {
        let (mut here, split) = open_all(std::slice::from_ref(p))?;
        if !all
            && let Some(sp) = split
            && !sp.test.is_empty()
        {
            here.retain(|l| sp.test.contains(&l.name));
        }
        s.extend(here);
    }
    crate::sessions::check_unique(&s)?;
    if s.is_empty() {
        return Err("no sessions to evaluate".into());
    }
    Ok(s)
}

/// Evaluates `model` on `refs`, whose frame rate is `ratio` times the
/// model's (1: the same; more: the forecast drawn at the sessions' rate).
pub(crate) fn run(
    model: &Model,
    refs: &EvalSessions<'_>,
    ratio: usize,
    seed_s: f64,
    renormalize: bool,
    with_drift: bool,
    with_reaction: bool,
    keep_frames: bool,
) -> Result<FullEval, String> {
    let inner = ModelForecaster::new(model, renormalize);
    let clocked = ClockedForecaster { inner, ratio };
    let f: &dyn Forecaster = if ratio > 1 { &clocked } else { &inner };
    let opts = EvalOptions { seed_s, keep_frames, ..EvalOptions::default() };
    let eval = evaluate(f, refs, &opts).map_err(|e| e.to_string())?;
    let drift = if with_drift {
        Some(drift(f, refs, &DriftOptions { seed_s, ..DriftOptions::default() }).map_err(|e| e.to_string())?)
    } else {
        None
    };
    let has_events = refs.has_events();
    let reaction = if with_reaction && has_events {
        let plan = plan_probes(refs, &ReactionOptions::default()).map_err(|e| e.to_string())?;
        Some(reaction_score(f, refs, &plan).map_err(|e| e.to_string())?)
    } else {
        None
    };
    Ok(FullEval { eval, drift, reaction })
}

pub(crate) fn to_json(r: &FullEval, keep_frames: bool) -> serde_json::Value {
    let mut eval = r.eval.clone();
    if !keep_frames {
        eval.strip_frames();
    }
    serde_json::json!({ "eval": eval, "drift": r.drift, "reaction": r.reaction })
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.3}"))
}

/// A short human-readable summary.
pub(crate) fn summary(r: &FullEval) -> String {
    let mut out = String::new();
    for m in &r.eval.modes {
        let a = &m.pooled.ape;
        let groups: Vec<String> = a.groups.iter().map(|g| format!("{:?} {:.2}", g.group, g.value)).collect();
        out += &format!(
            "{:<15} APE {:.2} cm ({}), angle {:.2} deg, {} frames\n",
            match m.mode {
                EvalMode::Autoregressive => "autoregressive",
                EvalMode::TeacherForced => "teacher-forced",
            },
            a.avg_cm,
            groups.join(", "),
            m.pooled.angle_deg,
            a.frames
        );
        if let Some(w) = &m.reaction_windows {
            let head = |a: &dram_eval::ApeSummary| {
                a.group(dram_data::skeleton::Group::Head).map_or("-".into(), |v| format!("{v:.2}"))
            };
            let by: Vec<String> = m
                .reaction_windows_by_type
                .iter()
                .map(|t| format!("{} {}", t.event_type.name(), head(&t.ape)))
                .collect();
            out += &format!(
                "                inside the reaction windows APE {:.2} cm, Head {} ({}), {} frames\n",
                w.avg_cm,
                head(w),
                by.join(", "),
                w.frames
            );
        }
        let axes = |a: &dram_eval::ApeSummary| {
            a.group_rms(dram_data::skeleton::Group::Head).map(|r| format!("{:.2} / {:.2} / {:.2}", r[0], r[1], r[2]))
        };
        if let Some(all) = axes(a) {
            let windows = m.reaction_windows.as_ref().and_then(axes);
            out += &format!(
                "                Head error sideways / up / forward (root mean square): {all} cm{}\n",
                windows.map_or(String::new(), |w| format!(", inside the reaction windows {w}"))
            );
        }
        let offsets = |a: &dram_eval::ApeSummary| {
            let g = dram_data::skeleton::Group::Head;
            Some(format!("{:.2} cm (offset {:.2} cm)", a.group_offset_free(g)?, a.group_offset(g)?))
        };
        if let Some(all) = offsets(a) {
            let windows = m.reaction_windows.as_ref().and_then(offsets);
            out += &format!(
                "                Head less each session's constant offset: {all}{}\n",
                windows.map_or(String::new(), |w| format!(", inside the reaction windows {w}"))
            );
        }
        if let Some(n) = &m.networks {
            let head = |a: Option<&dram_eval::ApeSummary>| {
                a.and_then(|a| a.group(dram_data::skeleton::Group::Head)).map_or("-".into(), |v| format!("{v:.2}"))
            };
            out += &format!(
                "                on their own: f_m APE {:.2} cm, Head {} (windows {}); f_d APE {:.2} cm, Head {} (windows {})\n",
                n.monadic.avg_cm,
                head(Some(&n.monadic)),
                head(n.monadic_windows.as_ref()),
                n.dyadic.avg_cm,
                head(Some(&n.dyadic)),
                head(n.dyadic_windows.as_ref())
            );
        }
        for c in &m.event_locked {
            let lags: Vec<f64> = [0.5, 1.0, 3.0, 8.0].into_iter().filter(|&l| c.at(l).is_some()).collect();
            if lags.is_empty() {
                continue;
            }
            let list = |f: fn((f64, f64)) -> f64| -> String {
                lags.iter().filter_map(|&l| c.at(l)).map(|v| format!("{:.1}", f(v))).collect::<Vec<_>>().join(" / ")
            };
            let lag_names: Vec<String> = lags.iter().map(|l| format!("{l}")).collect();
            out += &format!(
                "                after the avatar's {} {} ({}): {} moved {} s after the onset: recording {} cm, forecast {}\n",
                c.events.iter().max().copied().unwrap_or(0),
                c.event_type.name(),
                match c.cause {
                    dram_data::events::Cause::Own => "own",
                    dram_data::events::Cause::Interlocutor => "caused by the interlocutor",
                },
                c.point,
                lag_names.join(" / "),
                list(|v| v.0),
                list(|v| v.1)
            );
        }
        if let Some(d) = &m.delta {
            out += &format!(
                "                mean(delta) {:.3} +- {:.3} (min {:.3}, max {:.3})\n",
                d.pooled.mean, d.pooled.std, d.pooled.min, d.pooled.max
            );
        }
    }
    if let Some(d) = &r.drift {
        for h in &d.horizons {
            out += &format!(
                "drift {:>4.0} s     model {:.2} deg / {:.2} cm; hold the last pose {:.2} deg / {:.2} cm ({:.0} s covered)\n",
                h.horizon_s,
                h.model.mean_angle_deg,
                h.model.mean_ape_cm,
                h.hold.mean_angle_deg,
                h.hold.mean_ape_cm,
                h.covered_s
            );
        }
    }
    if let Some(rr) = &r.reaction {
        let o = &rr.overall;
        out += &format!(
            "reaction        REACT {} (cause {} - control {}), swap difference {} (lost {}, gained {}), AUC of mean(delta) {} ({} probes)\n",
            fmt(o.react),
            fmt(o.react_cause),
            fmt(o.react_control),
            fmt(o.swap),
            fmt(o.swap_lost),
            fmt(o.swap_gained),
            fmt(o.auc.as_ref().and_then(|a| a.auc)),
            o.probes
        );
        for t in &rr.by_response {
            let sc = &t.scores;
            out += &format!(
                "  {:<13} REACT {}, swap difference {} (lost {}, gained {}), AUC of mean(delta) {} ({} probes)\n",
                t.response_type.name(),
                fmt(sc.react),
                fmt(sc.swap),
                fmt(sc.swap_lost),
                fmt(sc.swap_gained),
                fmt(sc.auc.as_ref().and_then(|a| a.auc)),
                sc.probes
            );
        }
        out += &format!(
            "                the lag-averaged responses score REACT {} and swap {} (the most an L2 forecaster reaches)\n",
            fmt(o.lag_averaged),
            fmt(o.lag_averaged_swap)
        );
        out += &format!(
            "                the mean responses score REACT {} and swap {} (an L2 forecaster that knows a response comes, not its shape)\n",
            fmt(o.mean_response),
            fmt(o.mean_response_swap)
        );
        if let Some(t) = &o.timing {
            let at0 = t.swap_lost.get(t.swap_lost.len() / 2).copied();
            out += &format!(
                "                the lost response peaks with the forecast moved {:+.3} s ({}; {} on time): how late it reacts\n",
                t.best_shift_s,
                fmt(Some(t.best)),
                fmt(at0)
            );
        }
    }
    out
}

pub(crate) fn main(a: &crate::EvalArgs) -> Result<(), String> {
    let mut model = load_model(&a.model)?;
    model.set_weight_precision(a.weights);
    let sessions = eval_sessions(&a.sessions, a.all)?;
    let mut ratio = None;
    for s in &sessions {
        let r = fit_ratio(&model, s, &a.model)?;
        if *ratio.get_or_insert(r) != r {
            return Err(format!(
                "{}: at {} fps, but the first session is at {} fps: evaluate sessions of one rate at a time",
                s.dir().display(),
                s.fps(),
                sessions[0].fps()
            ));
        }
    }
    let ratio = ratio.unwrap_or(1);
    if ratio > 1 && !a.json {
        println!(
            "the model runs at {} fps on one frame in {ratio} of the sessions; its forecast is drawn at their {} fps (slerp between model frames, no added latency)",
            model.config().fps,
            sessions[0].fps()
        );
    }
    // Before the evaluation runs (a bad --out was found when the report was written).
    crate::outputs::check_file("--out", &a.out)?;
    let mut inputs = vec![crate::outputs::Input::file("model --model", &a.model)];
    inputs.extend(a.sessions.iter().map(|d| crate::outputs::Input::sessions("--sessions", d)));
    crate::outputs::not_an_input("--out", &a.out, &inputs)?;
    let refs = EvalSessions::new(&sessions.iter().collect::<Vec<_>>())?;
    let r = run(&model, &refs, ratio, a.seed_seconds, !a.raw_feedback, !a.no_drift, !a.no_reaction, a.frames)?;
    crate::interrupt::check()?;
    let json = to_json(&r, a.frames);
    write_json(&a.out, &json)?;
    if a.json {
        println!("{json}");
    } else {
        print!("{}", summary(&r));
        println!("report: {}", a.out.display());
    }
    Ok(())
}

/// Writes a JSON value atomically.
pub(crate) fn write_json(path: &Path, v: &serde_json::Value) -> Result<(), String> {
    let text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    dram_model::atomic_write(path, text.as_bytes()).map_err(|e| e.to_string())
}
