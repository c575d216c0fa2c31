//! `dram compare`: two `dram eval` reports of the same sessions, session by
//! session, with the paired t-test of one error (all frames, the reaction
//! windows or one reaction type's; every joint or one group), so that "A
//! forecasts better than B" comes with how sure one can be.

use dram_data::events::EventType;
use dram_data::skeleton::Group;
use dram_eval::{
    EvalMode, EvalReport, Frames, PairingUnit, SessionMeasure, SessionPair, paired_samples, paired_sessions,
    paired_t_test,
};
use std::path::Path;

/// Reads the evaluation of a `dram eval` report (its `eval` member).
fn read_eval(path: &Path) -> Result<EvalReport, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| format!("{}: not JSON ({e}); expected a `dram eval` report", path.display()))?;
    let eval = v.get("eval").ok_or_else(|| {
        format!("{}: no `eval` member; expected a report written by `dram eval --out`", path.display())
    })?;
    serde_json::from_value(eval.clone())
        .map_err(|e| format!("{}: `eval` is not an evaluation report ({e})", path.display()))
}

fn parse_mode(s: &str) -> Result<EvalMode, String> {
    match s {
        "autoregressive" | "free-running" => Ok(EvalMode::Autoregressive),
        "teacher_forced" | "teacher-forced" => Ok(EvalMode::TeacherForced),
        _ => Err(format!("--mode {s:?}: expected autoregressive or teacher_forced")),
    }
}

fn parse_group(s: &str) -> Result<Group, String> {
    Group::ALL
        .into_iter()
        .find(|g| g.name().eq_ignore_ascii_case(s))
        .ok_or_else(|| format!("--group {s:?}: expected one of {}", Group::ALL.map(|g| g.name()).join(", ")))
}

fn parse_window_type(s: &str) -> Result<EventType, String> {
    [EventType::Nod, EventType::PostureShift]
        .into_iter()
        .find(|t| t.name() == s)
        .ok_or_else(|| format!("--window-type {s:?}: expected nod or posture_shift"))
}

pub(crate) fn main(a: &crate::CompareArgs) -> Result<(), String> {
    let mode = parse_mode(&a.mode)?;
    let window_type = a.window_type.as_deref().map(parse_window_type).transpose()?;
    let frames = match (a.windows, window_type) {
        (false, None) => Frames::All,
        (true, None) => Frames::Windows,
        (true, Some(t)) => Frames::WindowsOf(t),
        (false, Some(_)) => return Err("--window-type picks among the reaction windows: add --windows".into()),
    };
    let measure =
        SessionMeasure { frames, group: a.group.as_deref().map(parse_group).transpose()?, offset_free: a.offset_free };
    let (ra, rb) = (read_eval(&a.a)?, read_eval(&a.b)?);
    let pick = |r: &EvalReport, path: &Path| {
        r.modes
            .iter()
            .find(|m| m.mode == mode)
            .cloned()
            .ok_or_else(|| format!("{}: no {} evaluation in this report", path.display(), mode.name()))
    };
    let (ma, mb) = (pick(&ra, &a.a)?, pick(&rb, &a.b)?);
    let both = |e: dram_eval::EvalError| format!("{} against {}: {e}", a.a.display(), a.b.display());
    let blocks = match a.pairing.as_str() {
        "sessions" => false,
        "blocks" => true,
        other => return Err(format!("--pairing {other:?}: expected sessions or blocks")),
    };
    if blocks && measure != SessionMeasure::default() {
        return Err(format!(
            "--pairing blocks pairs the average APE over all frames (the reports keep 5 s blocks of it only); drop --group, --windows (and --window-type) and --offset-free, or pair by sessions ({})",
            measure.label()
        ));
    }
    // Per session: each session's pair; per block: the blocks, and no session rows.
    let (pairs, xa, xb) = if blocks {
        let (xa, xb) = paired_samples(&ma, &mb, PairingUnit::default()).map_err(both)?;
        (Vec::<SessionPair>::new(), xa, xb)
    } else {
        let pairs = paired_sessions(&ma, &mb, measure).map_err(both)?;
        let (xa, xb) = pairs.iter().map(|p| (p.a, p.b)).unzip();
        (pairs, xa, xb)
    };
    let unit = if blocks { "5 s blocks" } else { "sessions" };
    let t = paired_t_test(&xa, &xb).map_err(|e| {
        let hint = if blocks { "" } else { " (too few sessions: try --pairing blocks for the average APE)" };
        format!("{}, paired by {unit}: {e}{hint}", measure.label())
    })?;
    let lower = xa.iter().zip(&xb).filter(|(x, y)| x < y).count();
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "a": a.a.display().to_string(), "b": a.b.display().to_string(),
                "mode": mode.name(), "measure": measure.label(), "windows": a.windows,
                "window_type": window_type.map(EventType::name),
                "group": measure.group.map(|g| g.name()), "offset_free": measure.offset_free, "pairing": unit,
                "sessions": pairs, "a_lower_in": lower, "t_test": t,
            })
        );
        return Ok(());
    }
    println!("{}, {}, paired by {unit} ({} pairs):", measure.label(), mode.name(), t.n);
    if !blocks {
        let w = pairs.iter().map(|p| p.session.len()).max().unwrap_or(7).max(7);
        println!("{:<w$}  {:>9}  {:>9}  {:>7}", "session", "A cm", "B cm", "A - B");
        for p in &pairs {
            println!("{:<w$}  {:>9.3}  {:>9.3}  {:>+7.3}", p.session, p.a, p.b, p.a - p.b);
        }
    }
    let verdict = if t.p_value < 0.05 {
        format!("{} is lower (p < 0.05)", if t.mean_diff < 0.0 { "A" } else { "B" })
    } else {
        "no difference at the 5% level".to_string()
    };
    println!(
        "A = {}, B = {}\nmean A {:.3} cm, B {:.3} cm; A - B {:+.3} cm (sd {:.3}, standard error {:.3}); A lower in {lower} of {} {unit}; t {}, df {}, p {:.3}: {verdict}",
        a.a.display(),
        a.b.display(),
        t.mean_a,
        t.mean_b,
        t.mean_diff,
        t.sd_diff,
        t.sd_diff / (t.n as f64).sqrt(),
        t.n,
        t.t.map_or("inf".into(), |v| format!("{v:.2}")),
        t.df,
        t.p_value
    );
    Ok(())
}
