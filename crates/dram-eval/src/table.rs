//! Table assembly for `dram table`: the paper's Table 1 (APE per group, with
//! the paired t-test of each TCN model against DRAM-TCN), a second table of
//! reaction and stability scores, and the data and SVG of Figure 6 (average
//! PCK against sigma for Early Fusion, DRAM w/o attention and DRAM).
//!
//! Rows follow the paper's grouping: *Interpersonal* (human_audio,
//! human_monadic), *Intrapersonal* (avatar_audio, avatar_monadic), *Both*
//! (early_fusion, dram_no_attention), *Adaptive* (dram); within a kind the
//! TCN row comes before the LSTM row. Models that were not given are left
//! out. Significance markers: `*` for `p < alpha`, `**` for `p < alpha / 5`
//! (0.05 and 0.01 by default); the best (lowest) value of each column is in
//! bold.

use dram_data::events::EventType;
use dram_data::skeleton::Group;
use dram_model::{Kind, Variant};
use serde::{Deserialize, Serialize};

use crate::compare::{Frames, PairingUnit, SessionMeasure, paired_samples, paired_sessions};
use crate::drift::DriftReport;
use crate::error::EvalError;
use crate::eval::{EvalMode, EvalReport, ModeReport};
use crate::reaction::ReactionReport;
use crate::svg::{LinePlot, Series};
use crate::ttest::{TTest, paired_t_test};

/// The APE columns of Table 1.
pub const COLUMNS: [&str; 8] = ["Avg", "Torso", "Head", "Neck", "RArm", "LArm", "RWrist", "LWrist"];

/// The row sections of Table 1 and their kinds.
pub const SECTIONS: [(&str, &[Kind]); 4] = [
    ("Interpersonal", &[Kind::HumanAudio, Kind::HumanMonadic]),
    ("Intrapersonal", &[Kind::AvatarAudio, Kind::AvatarMonadic]),
    ("Both", &[Kind::EarlyFusion, Kind::DramNoAttention]),
    ("Adaptive", &[Kind::Dram]),
];

/// The kinds of Figure 6.
pub const FIGURE6_KINDS: [Kind; 3] = [Kind::EarlyFusion, Kind::DramNoAttention, Kind::Dram];

/// The evaluations of one model.
#[derive(Debug, Clone, Copy)]
pub struct TableEntry<'a> {
    /// The kind.
    pub kind: Kind,
    /// The variant.
    pub variant: Variant,
    /// Its forecast evaluation.
    pub eval: &'a EvalReport,
    /// Its reaction score, if computed.
    pub reaction: Option<&'a ReactionReport>,
    /// Its drift, if computed.
    pub drift: Option<&'a DriftReport>,
}

/// Options of the tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableOptions {
    /// Which evaluation mode the tables show. Default autoregressive (the paper's).
    pub mode: EvalMode,
    /// The pairing of the t-test. Default 5 s blocks.
    pub pairing: PairingUnit,
    /// Significance level. Default 0.05.
    pub alpha: f64,
    /// Decimals of the printed values. Default 2.
    pub decimals: usize,
    /// The drift horizon shown in the reaction table, seconds. Default 60.
    pub drift_horizon_s: f64,
}

impl Default for TableOptions {
    fn default() -> Self {
        TableOptions {
            mode: EvalMode::Autoregressive,
            pairing: PairingUnit::default(),
            alpha: 0.05,
            decimals: 2,
            drift_horizon_s: 60.0,
        }
    }
}

/// A row label as in the paper: `DRAM (TCN)`.
pub fn row_label(kind: Kind, variant: Variant) -> String {
    format!("{} ({})", kind.label(), variant.name().to_uppercase())
}

/// One row of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// MODEL.md kind name.
    pub kind: String,
    /// `tcn` / `lstm`.
    pub variant: String,
    /// The printed label.
    pub label: String,
    /// APE per column of [`COLUMNS`], cm (`None` where the skeleton lacks the group).
    pub ape_cm: Vec<Option<f64>>,
    /// The t-test against the reference (TCN rows other than the reference).
    pub t_test: Option<TTest>,
    /// Its p-value.
    pub p_value: Option<f64>,
    /// The marker: `*`, `**` or empty.
    pub marker: String,
}

/// A section of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableSection {
    /// `Interpersonal`, `Intrapersonal`, `Both` or `Adaptive`.
    pub name: String,
    /// Its rows.
    pub rows: Vec<TableRow>,
}

/// The paper's Table 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1 {
    /// The options.
    pub options: TableOptions,
    /// The column names.
    pub columns: Vec<String>,
    /// The reference of the t-tests (`DRAM (TCN)`), when present.
    pub reference: Option<String>,
    /// The sections in order (empty ones left out).
    pub sections: Vec<TableSection>,
    /// Remarks (e.g. tests that could not be made).
    pub notes: Vec<String>,
    /// Seed seconds of the autoregressive evaluations.
    pub seed_s: Option<f64>,
}

fn mode_of<'a>(e: &TableEntry<'a>, mode: EvalMode) -> Result<&'a ModeReport, EvalError> {
    e.eval.mode(mode).ok_or_else(|| {
        EvalError::Mismatch(format!(
            "{} has no {} evaluation; evaluate every model in that mode",
            row_label(e.kind, e.variant),
            mode.name()
        ))
    })
}

fn check_entries(entries: &[TableEntry<'_>]) -> Result<(), EvalError> {
    for (i, e) in entries.iter().enumerate() {
        if entries[..i].iter().any(|x| x.kind == e.kind && x.variant == e.variant) {
            return Err(EvalError::Mismatch(format!("{} is listed twice", row_label(e.kind, e.variant))));
        }
        if let Some(k) = &e.eval.forecaster.kind
            && k != e.kind.name()
        {
            return Err(EvalError::Mismatch(format!(
                "the entry for {} holds the evaluation of a {k} model",
                row_label(e.kind, e.variant)
            )));
        }
    }
    Ok(())
}

/// The entries in table order: section by section, TCN before LSTM.
fn ordered<'e, 'a>(entries: &'e [TableEntry<'a>]) -> Vec<(&'static str, &'e TableEntry<'a>)> {
    let mut out = Vec::new();
    for (name, kinds) in SECTIONS {
        for k in kinds {
            for v in [Variant::Tcn, Variant::Lstm] {
                if let Some(e) = entries.iter().find(|e| e.kind == *k && e.variant == v) {
                    out.push((name, e));
                }
            }
        }
    }
    out
}

fn fmt(v: Option<f64>, d: usize) -> String {
    match v {
        Some(x) if x.is_finite() => {
            let t = format!("{x:.d$}");
            // A small negative value rounds to zero: print it without a sign.
            if t.starts_with('-') && t[1..].chars().all(|c| c == '0' || c == '.') { t[1..].to_string() } else { t }
        }
        _ => "—".into(),
    }
}

fn fmt_p(p: f64) -> String {
    if p < 1e-4 { format!("{p:.1e}") } else { format!("{p:.4}") }
}

/// A p-value in Table 2's three decimals; below 0.001 in exponent form (it
/// printed `0.000`).
fn fmt_p3(p: f64) -> String {
    if p < 1e-3 { format!("{p:.1e}") } else { format!("{p:.3}") }
}

/// Builds Table 1 from the models' evaluations.
pub fn table1(entries: &[TableEntry<'_>], opts: &TableOptions) -> Result<Table1, EvalError> {
    check_entries(entries)?;
    if !(opts.alpha > 0.0 && opts.alpha < 1.0) {
        return Err(EvalError::options("alpha", format!("{} is not a significance level in (0, 1)", opts.alpha)));
    }
    let reference = entries.iter().find(|e| e.kind == Kind::Dram && e.variant == Variant::Tcn);
    let ref_mode = reference.map(|r| mode_of(r, opts.mode)).transpose()?;
    let mut notes = Vec::new();
    if reference.is_none() {
        notes.push("no DRAM (TCN) evaluation: no t-tests".to_string());
    }
    let mut sections: Vec<TableSection> = Vec::new();
    let mut seed_s = None;
    for (name, e) in ordered(entries) {
        let m = mode_of(e, opts.mode)?;
        seed_s = seed_s.or(m.seed_s);
        let ape = &m.pooled.ape;
        let mut cols = vec![Some(ape.avg_cm)];
        cols.extend(Group::ALL.iter().map(|&g| ape.group(g)));
        let mut t_test = None;
        if let Some(r) = ref_mode
            && e.variant == Variant::Tcn
            && e.kind != Kind::Dram
        {
            let (a, b) = paired_samples(m, r, opts.pairing)?;
            if a.len() < 2 {
                notes.push(format!(
                    "{}: only {} pair(s) of {}; no t-test",
                    row_label(e.kind, e.variant),
                    a.len(),
                    opts.pairing.label()
                ));
            } else {
                t_test = Some(paired_t_test(&a, &b)?);
            }
        }
        let p_value = t_test.as_ref().map(|t| t.p_value);
        let marker = match p_value {
            Some(p) if p < opts.alpha / 5.0 => "**",
            Some(p) if p < opts.alpha => "*",
            _ => "",
        }
        .to_string();
        let row = TableRow {
            kind: e.kind.name().into(),
            variant: e.variant.name().into(),
            label: row_label(e.kind, e.variant),
            ape_cm: cols,
            t_test,
            p_value,
            marker,
        };
        match sections.last_mut() {
            Some(s) if s.name == name => s.rows.push(row),
            _ => sections.push(TableSection { name: name.into(), rows: vec![row] }),
        }
    }
    Ok(Table1 {
        options: opts.clone(),
        columns: COLUMNS.iter().map(|s| s.to_string()).collect(),
        reference: reference.map(|r| row_label(r.kind, r.variant)),
        sections,
        notes,
        seed_s,
    })
}

impl Table1 {
    /// The table as Markdown (a caption line, the table, the notes).
    pub fn to_markdown(&self) -> String {
        let d = self.options.decimals;
        let rows: Vec<&TableRow> = self.sections.iter().flat_map(|s| s.rows.iter()).collect();
        let best: Vec<Option<f64>> = (0..self.columns.len())
            .map(|c| rows.iter().filter_map(|r| r.ape_cm.get(c).copied().flatten()).min_by(f64::total_cmp))
            .collect();
        let mode = match self.options.mode {
            EvalMode::Autoregressive => match self.seed_s {
                Some(s) => format!("autoregressive forecasts seeded with {s} s of recorded pose"),
                None => "autoregressive forecasts".to_string(),
            },
            EvalMode::TeacherForced => "teacher-forced one-step forecasts".to_string(),
        };
        let mut s = format!("**Table 1.** APE (cm, lower is better) of {mode}.");
        if let Some(r) = &self.reference {
            s.push_str(&format!(
                " p: paired two-tailed t-test of each TCN model against {r} over {}; * p < {}, ** p < {}.",
                self.options.pairing.label(),
                self.options.alpha,
                self.options.alpha / 5.0
            ));
        }
        s.push_str("\n\n| Group | Model | ");
        s.push_str(&self.columns.join(" | "));
        let ptitle = self.reference.as_ref().map(|r| format!("p vs {r}"));
        if let Some(p) = &ptitle {
            s.push_str(&format!(" | {p}"));
        }
        s.push_str(" |\n|---|---|");
        s.push_str(&"---:|".repeat(self.columns.len() + usize::from(ptitle.is_some())));
        s.push('\n');
        for sec in &self.sections {
            for (i, r) in sec.rows.iter().enumerate() {
                let group = if i == 0 { sec.name.as_str() } else { "" };
                s.push_str(&format!("| {group} | {} |", r.label));
                for (c, v) in r.ape_cm.iter().enumerate() {
                    let text = fmt(*v, d);
                    // By what is printed: a value that prints as the best
                    // is bold too (4.5449 and 4.5351 both print 4.54).
                    let is_best = v.is_some() && fmt(best.get(c).copied().flatten(), d) == text;
                    if is_best {
                        s.push_str(&format!(" **{text}** |"));
                    } else {
                        s.push_str(&format!(" {text} |"));
                    }
                }
                if ptitle.is_some() {
                    match r.p_value {
                        Some(p) => s.push_str(&format!(" {}{} |", fmt_p(p), r.marker)),
                        None => s.push_str(" |"),
                    }
                }
                s.push('\n');
            }
        }
        for n in &self.notes {
            s.push_str(&format!("\n- {n}"));
        }
        if !self.notes.is_empty() {
            s.push('\n');
        }
        s
    }

    /// The table as a JSON value (the serde form of [`Table1`]).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// One row of the reaction and stability table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReactionRow {
    /// The printed label.
    pub label: String,
    /// MODEL.md kind name (`None` for the hold baseline).
    pub kind: Option<String>,
    /// `tcn` / `lstm`.
    pub variant: Option<String>,
    /// REACT per response type (in the table's `response_types` order).
    pub react: Vec<Option<f64>>,
    /// Swap difference per response type.
    pub swap: Vec<Option<f64>>,
    /// ROC AUC of `mean(delta)` on probes per response type (DRAM only).
    pub auc: Vec<Option<f64>>,
    /// ROC AUC of `mean(delta)` on probes, all response types.
    pub auc_probes: Option<f64>,
    /// ROC AUC of `mean(delta)` on the evaluated sessions, all reaction types.
    pub auc_sessions: Option<f64>,
    /// Head-group APE inside reaction windows, cm, in the table's mode.
    pub head_ape_in_reactions_cm: Option<f64>,
    /// The same for one-step forecasts from the recorded history (when the
    /// report has a teacher-forced evaluation).
    pub head_ape_in_reactions_teacher_forced_cm: Option<f64>,
    /// The paired two-tailed t-test, over the sessions with reaction
    /// windows, of this row's head APE inside them against DRAM (TCN)'s, in
    /// the table's mode (TCN rows other than DRAM (TCN), at least 2 sessions).
    #[serde(default)]
    pub head_ape_in_reactions_t_test: Option<TTest>,
    /// Head-group APE inside the windows of each response type on its own
    /// (in the table's `response_types` order), cm, in the table's mode.
    #[serde(default)]
    pub head_ape_in_reactions_by_type_cm: Vec<Option<f64>>,
    /// Head-group APE inside reaction windows less each session's constant
    /// offset of the head ([`crate::ApeSummary::groups_offset_free`]), cm,
    /// in the table's mode: the error that moves.
    #[serde(default)]
    pub head_ape_in_reactions_offset_free_cm: Option<f64>,
    /// Head-group APE inside reaction windows, cm, in the table's mode, of
    /// what the monadic network forecast on its own along the model's run
    /// (`zm`; DRAM and DRAM w/o attention).
    #[serde(default)]
    pub head_ape_in_reactions_monadic_cm: Option<f64>,
    /// The same for the dyadic network (`zd`).
    #[serde(default)]
    pub head_ape_in_reactions_dyadic_cm: Option<f64>,
    /// How much of the avatar's mirrored posture shifts the forecast keeps:
    /// the event-locked displacement of their point (the head's tip) 3 s
    /// after their onset, cm, in the table's mode (see [`crate::locked`]).
    #[serde(default)]
    pub mirror_kept_3s_cm: Option<f64>,
    /// Mean joint-angle error over the drift horizon, degrees.
    pub drift_deg: Option<f64>,
    /// APE over the drift horizon, cm.
    pub drift_cm: Option<f64>,
}

/// The reaction and stability table (issue 9 next to Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReactionTable {
    /// The response types of the REACT and swap columns.
    pub response_types: Vec<EventType>,
    /// The drift horizon asked for and the longest one covered, seconds.
    pub drift_horizon_s: f64,
    /// The longest free run the drift reports covered, seconds.
    pub drift_covered_s: Option<f64>,
    /// Rows in Table-1 order, then "Hold last pose".
    pub rows: Vec<ReactionRow>,
    /// The recording's displacement of [`ReactionRow::mirror_kept_3s_cm`]
    /// (the same data for every model; the first report that has it).
    #[serde(default)]
    pub mirror_kept_3s_recording_cm: Option<f64>,
    /// Decimals.
    pub decimals: usize,
}

/// Builds the reaction and stability table.
pub fn reaction_table(entries: &[TableEntry<'_>], opts: &TableOptions) -> Result<ReactionTable, EvalError> {
    check_entries(entries)?;
    let mut types: Vec<EventType> = Vec::new();
    for e in entries {
        if let Some(r) = e.reaction {
            for t in &r.by_response {
                if !types.contains(&t.response_type) {
                    types.push(t.response_type);
                }
            }
        }
    }
    let mut rows = Vec::new();
    let mut covered: Option<f64> = None;
    let mut hold: Option<(f64, f64)> = None;
    let reference = entries.iter().find(|e| e.kind == Kind::Dram && e.variant == Variant::Tcn);
    let ref_mode = reference.map(|r| mode_of(r, opts.mode)).transpose()?;
    let head_in = SessionMeasure { frames: Frames::Windows, group: Some(Group::Head), offset_free: false };
    // The recording's and the forecast's displacement 3 s after a mirror.
    let mirror = |m: &crate::eval::ModeReport| {
        m.event_locked
            .iter()
            .find(|c| c.event_type == EventType::PostureShift && c.cause == dram_data::events::Cause::Interlocutor)
            .and_then(|c| c.at(3.0))
    };
    let mut mirror_recording = None;
    for (_, e) in ordered(entries) {
        let m = mode_of(e, opts.mode)?;
        let head_t = match ref_mode {
            Some(r) if e.variant == Variant::Tcn && e.kind != Kind::Dram => {
                let pairs = paired_sessions(m, r, head_in)?;
                let (a, b): (Vec<f64>, Vec<f64>) = pairs.iter().map(|p| (p.a, p.b)).unzip();
                if a.len() >= 2 { Some(paired_t_test(&a, &b)?) } else { None }
            }
            _ => None,
        };
        let per_type = |pick: fn(&crate::reaction::ReactScores) -> Option<f64>| -> Vec<Option<f64>> {
            types.iter().map(|&t| e.reaction.and_then(|r| r.response(t)).and_then(pick)).collect()
        };
        let (react, swap) = (per_type(|s| s.react), per_type(|s| s.swap));
        // The head APE inside the windows of one network's own forecast.
        let network_head = |w: fn(&crate::eval::NetworkApe) -> Option<&crate::eval::ApeSummary>| {
            m.networks.as_ref().and_then(w).and_then(|a| a.group(Group::Head))
        };
        let auc = per_type(|s| s.auc.as_ref().and_then(|a| a.auc));
        let dh = e.drift.and_then(|d| d.horizon(opts.drift_horizon_s));
        let kept = mirror(m);
        mirror_recording = mirror_recording.or(kept.map(|k| k.0));
        if let Some(h) = dh {
            covered = Some(covered.map_or(h.covered_s, |c: f64| c.max(h.covered_s)));
            hold = hold.or(Some((h.hold.mean_angle_deg, h.hold.mean_ape_cm)));
        }
        rows.push(ReactionRow {
            label: row_label(e.kind, e.variant),
            kind: Some(e.kind.name().into()),
            variant: Some(e.variant.name().into()),
            react,
            swap,
            auc,
            auc_probes: e.reaction.and_then(|r| r.overall.auc.as_ref()).and_then(|a| a.auc),
            auc_sessions: m.auc(None).and_then(|a| a.auc.auc),
            head_ape_in_reactions_cm: m.reaction_windows.as_ref().and_then(|a| a.group(Group::Head)),
            head_ape_in_reactions_teacher_forced_cm: e
                .eval
                .mode(EvalMode::TeacherForced)
                .and_then(|t| t.reaction_windows.as_ref())
                .and_then(|a| a.group(Group::Head)),
            head_ape_in_reactions_t_test: head_t,
            head_ape_in_reactions_by_type_cm: types
                .iter()
                .map(|&t| {
                    let w = m.reaction_windows_by_type.iter().find(|w| w.event_type == t);
                    w.and_then(|w| w.ape.group(Group::Head))
                })
                .collect(),
            head_ape_in_reactions_offset_free_cm: m
                .reaction_windows
                .as_ref()
                .and_then(|a| a.group_offset_free(Group::Head)),
            head_ape_in_reactions_monadic_cm: network_head(|n| n.monadic_windows.as_ref()),
            head_ape_in_reactions_dyadic_cm: network_head(|n| n.dyadic_windows.as_ref()),
            mirror_kept_3s_cm: kept.map(|k| k.1),
            drift_deg: dh.map(|h| h.model.mean_angle_deg),
            drift_cm: dh.map(|h| h.model.mean_ape_cm),
        });
    }
    // The lag-averaged and the mean responses (data only: the same plan for
    // every model).
    if let Some(r) = entries.iter().find_map(|e| e.reaction) {
        type Pick = fn(&crate::reaction::ReactScores) -> Option<f64>;
        let picks: [(&str, Pick, Pick); 2] = [
            ("Lag-averaged response", |s| s.lag_averaged, |s| s.lag_averaged_swap),
            ("Mean response", |s| s.mean_response, |s| s.mean_response_swap),
        ];
        for (label, react, swap) in picks {
            rows.push(ReactionRow {
                label: label.into(),
                kind: None,
                variant: None,
                react: types.iter().map(|&t| r.response(t).and_then(react)).collect(),
                swap: types.iter().map(|&t| r.response(t).and_then(swap)).collect(),
                auc: vec![None; types.len()],
                auc_probes: None,
                auc_sessions: None,
                head_ape_in_reactions_cm: None,
                head_ape_in_reactions_teacher_forced_cm: None,
                head_ape_in_reactions_t_test: None,
                head_ape_in_reactions_by_type_cm: vec![None; types.len()],
                head_ape_in_reactions_offset_free_cm: None,
                head_ape_in_reactions_monadic_cm: None,
                head_ape_in_reactions_dyadic_cm: None,
                mirror_kept_3s_cm: None,
                drift_deg: None,
                drift_cm: None,
            });
        }
    }
    // A still pose scores 0 by construction (see `crate::reaction`), in the
    // columns some model has a value for.
    let col = |k: usize, swap: bool| {
        rows.iter().any(|r: &ReactionRow| if swap { r.swap[k].is_some() } else { r.react[k].is_some() }).then_some(0.0)
    };
    let (react, swap): (Vec<Option<f64>>, Vec<Option<f64>>) =
        (0..types.len()).map(|k| (col(k, false), col(k, true))).unzip();
    rows.push(ReactionRow {
        label: "Hold last pose".into(),
        kind: None,
        variant: None,
        react,
        swap,
        auc: vec![None; types.len()],
        auc_probes: None,
        auc_sessions: None,
        head_ape_in_reactions_cm: None,
        head_ape_in_reactions_teacher_forced_cm: None,
        head_ape_in_reactions_t_test: None,
        head_ape_in_reactions_by_type_cm: vec![None; types.len()],
        head_ape_in_reactions_offset_free_cm: None,
        head_ape_in_reactions_monadic_cm: None,
        head_ape_in_reactions_dyadic_cm: None,
        mirror_kept_3s_cm: None,
        drift_deg: hold.map(|h| h.0),
        drift_cm: hold.map(|h| h.1),
    });
    Ok(ReactionTable {
        response_types: types,
        drift_horizon_s: opts.drift_horizon_s,
        drift_covered_s: covered,
        rows,
        mirror_kept_3s_recording_cm: mirror_recording,
        decimals: opts.decimals,
    })
}

impl ReactionTable {
    /// The table as Markdown.
    pub fn to_markdown(&self) -> String {
        let d = self.decimals;
        let horizon = match self.drift_covered_s {
            Some(c) if c + 1e-9 < self.drift_horizon_s => format!("{} s (covered {c:.1} s)", self.drift_horizon_s),
            _ => format!("{} s", self.drift_horizon_s),
        };
        let mut s = String::from(
            "**Table 2.** Reactions and stability. REACT: match of the forecast's motion with the planted response after the interlocutor's cause, minus the same at quiet control times (recording about 1, still pose 0). Swap: change of that match when the interlocutor is replaced by another take's (0 for a model that ignores the interlocutor). Lag-averaged response: what a forecaster scores that forecasts the recorded response averaged over the lags of the other responses of its type (the most an L2-trained model can reach when the lag cannot be told from its inputs). Mean response: the same for the mean of the other responses of its type, lags, shapes and amplitudes all averaged (an L2-trained model that knows a response comes but nothing else about it). AUC: ROC AUC of mean(delta) for reaction windows, per response type on probes, then for all types on probes and on the whole sessions. Head APE in reactions: of the head group inside the reaction windows, in the table's mode and for one-step forecasts from the recorded history (teacher-forced); p: its paired two-tailed t-test against DRAM (TCN) over the sessions (TCN rows); then inside the windows of each response type on its own; then less each session's constant offset of the head (the vector that, taken out of every frame's error, leaves the smallest APE: the error that moves); then, for DRAM and DRAM w/o attention, what the monadic network f_m and the dyadic network f_d forecast on their own along the model's run (zm, zd; DRAM mixes them by delta, DRAM w/o attention forecasts zd). Mirror kept at 3 s: how far the forecast moves the head's tip along the avatar's mirrored posture shifts 3 s after their onset, in the table's mode (cm; a shift carried out and given back scores near 0",
        );
        s.push_str(&match self.mirror_kept_3s_recording_cm {
            Some(r) => format!("; the recording: {})", fmt(Some(r), d)),
            None => ")".into(),
        });
        s.push_str(". ");
        s.push_str(&format!(
            "Drift: mean joint-angle error (deg) and APE (cm) of free-running forecasts over {horizon}.\n\n| Model |"
        ));
        let mut ncols = 0;
        for t in &self.response_types {
            let n = t.name();
            s.push_str(&format!(" REACT {n} | Swap {n} | AUC {n} |"));
            ncols += 3;
        }
        s.push_str(" AUC probes | AUC sessions | Head APE in reactions (cm) | p vs DRAM (TCN) |");
        for t in &self.response_types {
            s.push_str(&format!(" Head APE in {} windows (cm) |", t.name()));
            ncols += 1;
        }
        s.push_str(" Head APE in reactions less the offsets (cm) | Head APE in reactions, teacher-forced (cm) | Head APE in reactions, f_m alone (cm) | Head APE in reactions, f_d alone (cm) | Mirror kept at 3 s (cm) | Drift (deg) | Drift (cm) |\n|---|");
        ncols += 11;
        s.push_str(&"---:|".repeat(ncols));
        s.push('\n');
        for r in &self.rows {
            s.push_str(&format!("| {} |", r.label));
            for ((a, b), c) in r.react.iter().zip(&r.swap).zip(&r.auc) {
                s.push_str(&format!(" {} | {} | {} |", fmt(*a, d), fmt(*b, d), fmt(*c, d)));
            }
            let p = r.head_ape_in_reactions_t_test.as_ref().map_or("—".to_string(), |t| fmt_p3(t.p_value));
            s.push_str(&format!(
                " {} | {} | {} | {p} |",
                fmt(r.auc_probes, d),
                fmt(r.auc_sessions, d),
                fmt(r.head_ape_in_reactions_cm, d)
            ));
            for i in 0..self.response_types.len() {
                s.push_str(&format!(" {} |", fmt(r.head_ape_in_reactions_by_type_cm.get(i).copied().flatten(), d)));
            }
            s.push_str(&format!(
                " {} | {} | {} | {} | {} | {} | {} |\n",
                fmt(r.head_ape_in_reactions_offset_free_cm, d),
                fmt(r.head_ape_in_reactions_teacher_forced_cm, d),
                fmt(r.head_ape_in_reactions_monadic_cm, d),
                fmt(r.head_ape_in_reactions_dyadic_cm, d),
                fmt(r.mirror_kept_3s_cm, d),
                fmt(r.drift_deg, d),
                fmt(r.drift_cm, d)
            ));
        }
        s
    }

    /// The table as a JSON value.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

/// One line of Figure 6.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PckSeries {
    /// MODEL.md kind name.
    pub kind: String,
    /// The legend label.
    pub label: String,
    /// Average PCK per sigma.
    pub pck: Vec<f64>,
}

/// Figure 6: average PCK against sigma.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure6 {
    /// The variant shown.
    pub variant: String,
    /// The evaluation mode.
    pub mode: EvalMode,
    /// The thresholds.
    pub sigmas: Vec<f64>,
    /// One line per kind of [`FIGURE6_KINDS`] present.
    pub series: Vec<PckSeries>,
}

/// Figure 6 from the evaluations of Early Fusion, DRAM w/o attention and DRAM of `variant`.
pub fn figure6(entries: &[TableEntry<'_>], variant: Variant, mode: EvalMode) -> Result<Figure6, EvalError> {
    check_entries(entries)?;
    let mut sigmas: Option<Vec<f64>> = None;
    let mut series = Vec::new();
    for k in FIGURE6_KINDS {
        let Some(e) = entries.iter().find(|e| e.kind == k && e.variant == variant) else { continue };
        let m = mode_of(e, mode)?;
        let c = &m.pooled.pck;
        match &sigmas {
            None => sigmas = Some(c.sigmas.clone()),
            Some(s) if *s != c.sigmas => {
                return Err(EvalError::Mismatch(format!(
                    "{} was evaluated at other PCK thresholds ({:?} vs {:?})",
                    row_label(e.kind, e.variant),
                    c.sigmas,
                    s
                )));
            }
            _ => {}
        }
        series.push(PckSeries { kind: k.name().into(), label: k.label().into(), pck: c.overall.clone() });
    }
    Ok(Figure6 { variant: variant.name().into(), mode, sigmas: sigmas.unwrap_or_default(), series })
}

impl Figure6 {
    /// The plot (x: sigma, y: PCK in `[0, 1]`).
    pub fn plot(&self) -> LinePlot {
        let mut p = LinePlot::new(
            &format!("Average PCK ({}, {})", self.variant.to_uppercase(), self.mode.name().replace('_', "-")),
            "threshold sigma (fraction of max(h, w))",
            "average PCK",
        );
        p.y_range = Some((0.0, 1.0));
        if let (Some(lo), Some(hi)) = (self.sigmas.first(), self.sigmas.last())
            && hi > lo
        {
            p.x_range = Some((lo.min(0.0), *hi));
        }
        p.series = self
            .series
            .iter()
            .map(|s| Series {
                label: s.label.clone(),
                points: self.sigmas.iter().copied().zip(s.pck.iter().copied()).collect(),
            })
            .collect();
        p
    }

    /// `pck.svg`.
    pub fn to_svg(&self) -> String {
        self.plot().to_svg()
    }

    /// The figure's data as a JSON value.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::auc::Auc;
    use crate::eval::EvalOptions;
    use crate::eval::{ApeSummary, EventAuc, GroupValue, Metrics, PckCurve, SessionEval};
    use crate::forecaster::ForecasterInfo;

    /// A fabricated evaluation: APE `base + group index / 10` per group, 40
    /// blocks of 5 s at 10 fps whose per-frame APE is `base + noise(block)`,
    /// the noise a permutation pattern of the block index.
    fn report(kind: Kind, variant: Variant, base: f64, noise: f64, pattern: usize) -> EvalReport {
        let groups: Vec<GroupValue> = Group::ALL
            .iter()
            .enumerate()
            .map(|(i, &g)| GroupValue { group: g, value: base + i as f64 / 10.0 })
            .collect();
        let ape = ApeSummary {
            frames: 2000,
            avg_cm: base,
            groups,
            joints: Vec::new(),
            groups_rms: Vec::new(),
            groups_offset: Vec::new(),
            groups_offset_free: Vec::new(),
            avg_offset_free_cm: None,
        };
        let pck = PckCurve {
            frames: 2000,
            sigmas: vec![0.0, 0.1, 0.2],
            overall: vec![0.0, 1.0 / base, 2.0 / base],
            groups: Vec::new(),
        };
        let metrics = Metrics { frames: 2000, ape: ape.clone(), pck, angle_deg: base };
        let frame_ape_cm: Vec<f32> =
            (0..2000).map(|f| (base + noise * (((f / 50) * pattern % 13) as f64 / 13.0 - 0.5)) as f32).collect();
        let s = SessionEval {
            session: "s".into(),
            frames: 2010,
            fps: 10.0,
            first_forecast: 10,
            metrics: metrics.clone(),
            reaction_windows: Some(ape.clone()),
            reaction_windows_by_type: Vec::new(),
            delta: None,
            networks: None,
            frame_ape_cm,
            frame_angle_deg: Vec::new(),
            block_ape_cm: Vec::new(),
            block_s: 0.0,
        };
        let mode = ModeReport {
            mode: EvalMode::Autoregressive,
            seed_s: Some(1.0),
            pooled: metrics,
            reaction_windows: Some(ape),
            reaction_windows_by_type: Vec::new(),
            delta: None,
            networks: None,
            event_locked: Vec::new(),
            event_auc: vec![EventAuc { event_type: None, auc: Auc { positives: 3, negatives: 5, auc: Some(0.7) } }],
            sessions: vec![s],
        };
        EvalReport {
            forecaster: ForecasterInfo {
                name: format!("{kind} {variant}"),
                kind: Some(kind.name().into()),
                variant: Some(variant.name().into()),
                fps: Some(10.0),
                renormalize_feedback: Some(true),
                output_fps: None,
            },
            options: EvalOptions::default(),
            modes: vec![mode],
        }
    }

    /// A value that prints as the column's best is bold too (4.5449 and
    /// 4.5351 both print 4.54; only the lower was bold); Table 2's p-values
    /// below 0.001 print in exponent form (they printed 0.000).
    #[test]
    fn ties_in_print_are_all_bold_and_small_p_values_show() {
        let row = |label: &str, v: f64| TableRow {
            kind: "k".into(),
            variant: "tcn".into(),
            label: label.into(),
            ape_cm: vec![Some(v)],
            t_test: None,
            p_value: None,
            marker: String::new(),
        };
        let t = Table1 {
            options: TableOptions::default(),
            columns: vec!["Head".into()],
            reference: None,
            sections: vec![TableSection {
                name: "Both".into(),
                rows: vec![row("A", 4.5449), row("B", 4.5351), row("C", 4.56)],
            }],
            notes: vec![],
            seed_s: None,
        };
        let md = t.to_markdown();
        assert!(md.contains("| A | **4.54** |") && md.contains("| B | **4.54** |"), "{md}");
        assert!(md.contains("| C | 4.56 |"), "{md}");
        assert_eq!(fmt_p3(3.18e-5), "3.2e-5");
        assert_eq!(fmt_p3(0.0104), "0.010");
    }

    #[test]
    fn table1_layout_tests_and_markers() {
        let mut reports = Vec::new();
        for (i, k) in Kind::ALL.iter().enumerate() {
            for v in [Variant::Tcn, Variant::Lstm] {
                // DRAM-TCN best (3.0); early fusion TCN almost equal and noisy.
                let base = if *k == Kind::Dram { 3.0 } else { 4.0 + i as f64 * 0.1 };
                let ef = *k == Kind::EarlyFusion && v == Variant::Tcn;
                let base = if ef { 3.0005 } else { base };
                reports.push((*k, v, report(*k, v, base, 1.0, if ef { 31 } else { 7919 })));
            }
        }
        let entries: Vec<TableEntry<'_>> = reports
            .iter()
            .map(|(k, v, r)| TableEntry { kind: *k, variant: *v, eval: r, reaction: None, drift: None })
            .collect();
        let t = table1(&entries, &TableOptions::default()).unwrap();
        assert_eq!(
            t.sections.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(),
            ["Interpersonal", "Intrapersonal", "Both", "Adaptive"]
        );
        assert_eq!(t.sections[0].rows[0].label, "Human audio (TCN)");
        assert_eq!(t.sections[0].rows[1].label, "Human audio (LSTM)");
        assert_eq!(t.sections.iter().map(|s| s.rows.len()).sum::<usize>(), 14);
        let row = |label: &str| t.sections.iter().flat_map(|s| &s.rows).find(|r| r.label == label).unwrap();
        // The APE columns in order: Avg, then the groups.
        assert_eq!(row("DRAM (TCN)").ape_cm[0], Some(3.0));
        assert_eq!(row("DRAM (TCN)").ape_cm[3], Some(3.2));
        // t-tests only for TCN rows other than DRAM (TCN).
        assert!(row("DRAM (TCN)").p_value.is_none() && row("Human audio (LSTM)").p_value.is_none());
        // Same noise pattern, +1 cm everywhere: highly significant.
        assert!(row("Human audio (TCN)").p_value.unwrap() < 1e-10);
        assert_eq!(row("Human audio (TCN)").marker, "**");
        // Early fusion: 0.0005 cm worse on average with another noise
        // pattern: not significant. The pairs are the 40 block means, so the
        // mean difference is the difference of the frame means.
        let ef = row("Early fusion (TCN)");
        let tt = ef.t_test.as_ref().unwrap();
        assert_eq!(tt.n, 40);
        let fm = |r: &EvalReport| r.modes[0].sessions[0].frame_ape_cm.iter().map(|&v| v as f64).sum::<f64>() / 2000.0;
        let find = |k: Kind| &reports.iter().find(|x| x.0 == k && x.1 == Variant::Tcn).unwrap().2;
        assert!((tt.mean_diff - (fm(find(Kind::EarlyFusion)) - fm(find(Kind::Dram)))).abs() < 1e-9);
        assert!(ef.p_value.unwrap() > 0.05 && ef.marker.is_empty(), "{tt:?}");
        let md = t.to_markdown();
        assert!(md.contains(
            "| Group | Model | Avg | Torso | Head | Neck | RArm | LArm | RWrist | LWrist | p vs DRAM (TCN) |"
        ));
        assert!(md.contains("| Adaptive | DRAM (TCN) | **3.00** |"), "{md}");
        assert!(md.contains("| Interpersonal | Human audio (TCN) |"));
        assert!(md.contains("e-") && md.contains("**"), "{md}");
        let j = t.to_json();
        assert_eq!(j["sections"][3]["rows"][0]["label"], "DRAM (TCN)");
        assert_eq!(j["columns"][7], "LWrist");
        // Duplicates and wrong entries are refused; a missing reference is a note.
        let dup = [entries[0], entries[0]];
        assert!(table1(&dup, &TableOptions::default()).unwrap_err().to_string().contains("twice"));
        let wrong = [TableEntry { kind: Kind::Dram, ..entries[0] }];
        assert!(table1(&wrong, &TableOptions::default()).is_err());
        let few = table1(&entries[..4], &TableOptions::default()).unwrap();
        assert_eq!(few.reference, None);
        assert!(few.notes[0].contains("no t-tests"));
        assert!(!few.to_markdown().contains("p vs"));
    }

    #[test]
    fn numbers_print_without_negative_zero() {
        assert_eq!(fmt(Some(-0.001), 2), "0.00");
        assert_eq!(fmt(Some(-0.01), 2), "-0.01");
        assert_eq!(fmt(Some(1.005), 1), "1.0");
        assert_eq!(fmt(None, 2), "—");
        assert_eq!(fmt(Some(f64::NAN), 2), "—");
        assert_eq!(fmt_p(0.012345), "0.0123");
        assert_eq!(fmt_p(2.2e-5), "2.2e-5");
    }

    #[test]
    fn figure6_and_reaction_table() {
        let reps: Vec<(Kind, EvalReport)> = [Kind::EarlyFusion, Kind::DramNoAttention, Kind::Dram, Kind::HumanAudio]
            .iter()
            .map(|&k| (k, report(k, Variant::Tcn, 2.0 + k as u8 as f64, 0.1, 7919)))
            .collect();
        let entries: Vec<TableEntry<'_>> = reps
            .iter()
            .map(|(k, r)| TableEntry { kind: *k, variant: Variant::Tcn, eval: r, reaction: None, drift: None })
            .collect();
        let f = figure6(&entries, Variant::Tcn, EvalMode::Autoregressive).unwrap();
        assert_eq!(f.series.len(), 3);
        assert_eq!(
            f.series.iter().map(|s| s.kind.as_str()).collect::<Vec<_>>(),
            ["early_fusion", "dram_no_attention", "dram"]
        );
        assert_eq!(f.sigmas, vec![0.0, 0.1, 0.2]);
        let svg = f.to_svg();
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert!(svg.contains(">DRAM w/o attention</text>"));
        assert!(figure6(&entries, Variant::Lstm, EvalMode::Autoregressive).unwrap().series.is_empty());
        let rt = reaction_table(&entries, &TableOptions::default()).unwrap();
        assert_eq!(rt.rows.len(), 5);
        assert_eq!(rt.rows[4].label, "Hold last pose");
        assert_eq!(rt.rows[0].label, "Human audio (TCN)");
        assert_eq!(rt.rows[0].auc_sessions, Some(0.7));
        assert_eq!(rt.rows[0].head_ape_in_reactions_cm, Some(2.0 + Kind::HumanAudio as u8 as f64 + 0.1));
        let md = rt.to_markdown();
        assert!(md.contains("| Hold last pose |"), "{md}");
        assert_eq!(md.lines().filter(|l| l.starts_with('|')).count(), 7);
    }

    /// A reaction report with the given (response type, swap, AUC) scores;
    /// REACT is the swap + 0.1 and the overall AUC 0.6 where any type has one.
    fn reaction(kind: Kind, types: &[(&str, f64, Option<f64>)]) -> ReactionReport {
        let scores = |swap: f64, auc: Option<f64>| {
            serde_json::json!({"probes": 4, "with_control": 4, "with_swap": 4, "react": swap + 0.1, "swap": swap,
                "auc": auc.map(|a| serde_json::json!({"positives": 3, "negatives": 5, "auc": a}))})
        };
        let any_auc = types.iter().any(|t| t.2.is_some()).then_some(0.6);
        serde_json::from_value(serde_json::json!({
            "forecaster": {"name": kind.name(), "kind": kind.name(), "variant": "tcn", "fps": 10.0, "renormalize_feedback": true},
            "options": crate::reaction::ReactionOptions::default(),
            "overall": scores(0.5, any_auc),
            "by_response": types.iter().map(|&(t, sw, a)| serde_json::json!({"response_type": t, "cause_type": null, "scores": scores(sw, a)})).collect::<Vec<_>>(),
            "by_cause": [], "probes": [], "skipped": [],
        }))
        .unwrap()
    }

    #[test]
    fn reaction_table_has_react_swap_and_auc_per_response_type() {
        let mut evals: Vec<EvalReport> =
            [Kind::Dram, Kind::HumanAudio].iter().map(|&k| report(k, Variant::Tcn, 3.0, 0.1, 7919)).collect();
        // DRAM also has a teacher-forced evaluation, with a head APE of 1.5
        // + the head group's index / 10 inside reactions.
        let mut tf = evals[0].modes[0].clone();
        tf.mode = EvalMode::TeacherForced;
        for g in &mut tf.reaction_windows.as_mut().unwrap().groups {
            g.value -= 1.5;
        }
        evals[0].modes.push(tf);
        let head = Group::ALL.iter().position(|&g| g == Group::Head).unwrap() as f64 / 10.0;
        // DRAM's nod windows on their own: the windows' APE + 0.25 (no posture-shift windows).
        let mut nods = evals[0].modes[0].reaction_windows.clone().unwrap();
        for g in &mut nods.groups {
            g.value += 0.25;
        }
        evals[0].modes[0].reaction_windows_by_type =
            vec![crate::eval::TypedApe { event_type: EventType::Nod, ape: nods }];
        // DRAM's head less its offsets inside the windows: the windows' APE - 0.4.
        let w = evals[0].modes[0].reaction_windows.as_mut().unwrap();
        w.groups_offset_free = w.groups.iter().map(|g| GroupValue { group: g.group, value: g.value - 0.4 }).collect();
        // DRAM's networks on their own inside the windows: f_m + 0.5, f_d - 0.25.
        let windows = evals[0].modes[0].reaction_windows.clone().unwrap();
        let shifted = |by: f64| {
            let mut a = windows.clone();
            for g in &mut a.groups {
                g.value += by;
            }
            a
        };
        evals[0].modes[0].networks = Some(crate::eval::NetworkApe {
            monadic: shifted(9.0),
            dyadic: shifted(9.0),
            monadic_windows: Some(shifted(0.5)),
            dyadic_windows: Some(shifted(-0.25)),
        });
        // DRAM's event-locked curves: its mirrors' is the column, at 3 s.
        let curve = |event_type, cause, rec: f64, fc: f64| crate::locked::LockedCurve {
            event_type,
            cause,
            point: "head".into(),
            lags_s: vec![1.0, 3.0],
            recording_cm: vec![rec + 1.0, rec],
            forecast_cm: vec![fc + 1.0, fc],
            events: vec![4, 3],
        };
        use dram_data::events::Cause;
        evals[0].modes[0].event_locked = vec![
            curve(EventType::Nod, Cause::Interlocutor, 0.5, 0.25),
            curve(EventType::PostureShift, Cause::Own, 10.0, 1.0),
            curve(EventType::PostureShift, Cause::Interlocutor, 8.5, 0.75),
        ];
        let dram = reaction(Kind::Dram, &[("nod", 0.57, Some(0.91)), ("posture_shift", 0.12, Some(0.52))]);
        // Human audio scores only nods here: the posture-shift cells stay empty.
        let human = reaction(Kind::HumanAudio, &[("nod", 0.7, None)]);
        let entries = [
            TableEntry { kind: Kind::Dram, variant: Variant::Tcn, eval: &evals[0], reaction: Some(&dram), drift: None },
            TableEntry {
                kind: Kind::HumanAudio,
                variant: Variant::Tcn,
                eval: &evals[1],
                reaction: Some(&human),
                drift: None,
            },
        ];
        let rt = reaction_table(&entries, &TableOptions::default()).unwrap();
        assert_eq!(rt.response_types, [EventType::Nod, EventType::PostureShift]);
        let row = |label: &str| rt.rows.iter().find(|r| r.label == label).unwrap();
        let d = row("DRAM (TCN)");
        assert_eq!(d.swap, [Some(0.57), Some(0.12)]);
        assert_eq!(d.auc, [Some(0.91), Some(0.52)]);
        assert_eq!(d.auc_probes, Some(0.6));
        assert_eq!(d.head_ape_in_reactions_cm, Some(3.0 + head));
        assert_eq!(d.head_ape_in_reactions_teacher_forced_cm, Some(3.0 + head - 1.5));
        assert_eq!(d.head_ape_in_reactions_by_type_cm, [Some(3.0 + head + 0.25), None]);
        assert_eq!(d.head_ape_in_reactions_offset_free_cm, Some(3.0 + head - 0.4));
        assert_eq!(d.head_ape_in_reactions_monadic_cm, Some(3.0 + head + 0.5));
        assert_eq!(d.head_ape_in_reactions_dyadic_cm, Some(3.0 + head - 0.25));
        assert_eq!(d.mirror_kept_3s_cm, Some(0.75));
        assert_eq!(rt.mirror_kept_3s_recording_cm, Some(8.5));
        let h = row("Human audio (TCN)");
        assert_eq!(h.mirror_kept_3s_cm, None);
        assert_eq!(
            (h.swap.as_slice(), h.auc.as_slice(), h.auc_probes),
            (&[Some(0.7), None][..], &[None, None][..], None)
        );
        assert_eq!(h.head_ape_in_reactions_teacher_forced_cm, None);
        assert_eq!(h.head_ape_in_reactions_by_type_cm, [None, None]);
        assert_eq!(h.head_ape_in_reactions_offset_free_cm, None);
        assert_eq!((h.head_ape_in_reactions_monadic_cm, h.head_ape_in_reactions_dyadic_cm), (None, None));
        assert_eq!(row("Hold last pose").swap, [Some(0.0), Some(0.0)]);
        let md = rt.to_markdown();
        let header = md.lines().find(|l| l.starts_with("| Model |")).unwrap();
        assert!(
            header.starts_with("| Model | REACT nod | Swap nod | AUC nod | REACT posture_shift | Swap posture_shift | AUC posture_shift | AUC probes |"),
            "{header}"
        );
        assert!(
            header.contains("| p vs DRAM (TCN) | Head APE in nod windows (cm) | Head APE in posture_shift windows (cm) | Head APE in reactions less the offsets (cm) | Head APE in reactions, teacher-forced (cm) | Head APE in reactions, f_m alone (cm) | Head APE in reactions, f_d alone (cm) | Mirror kept at 3 s (cm) | Drift (deg) |"),
            "{header}"
        );
        assert!(md.contains("the recording: 8.50)"), "{md}");
        let dram_line = md.lines().find(|l| l.starts_with("| DRAM (TCN) |")).unwrap();
        // One session each: no t-test of the head APE (p "—").
        let tail = format!(
            " 0.60 | 0.70 | {:.2} | — | {:.2} | — | {:.2} | {:.2} | {:.2} | {:.2} | 0.75 | — | — |",
            3.0 + head,
            3.25 + head,
            2.6 + head,
            1.5 + head,
            3.5 + head,
            2.75 + head
        );
        assert!(dram_line.starts_with("| DRAM (TCN) | 0.67 | 0.57 | 0.91 | 0.22 | 0.12 | 0.52 |"), "{dram_line}");
        assert!(dram_line.ends_with(&tail), "{dram_line} should end with {tail}");
        // Every line has the header's number of cells.
        let cells = |l: &str| l.matches('|').count();
        assert!(md.lines().filter(|l| l.starts_with('|')).all(|l| cells(l) == cells(header)), "{md}");
    }

    #[test]
    fn reaction_table_tests_the_head_ape_in_reactions_against_dram_by_session() {
        // Three sessions each; the head APE inside the windows of session i
        // is `base + head + bump[i]`.
        let head_ix = Group::ALL.iter().position(|&g| g == Group::Head).unwrap();
        let with_sessions = |kind: Kind, variant: Variant, base: f64, bump: [f64; 3]| {
            let mut r = report(kind, variant, base, 0.1, 7919);
            let one = r.modes[0].sessions[0].clone();
            r.modes[0].sessions = (0..3)
                .map(|i| {
                    let mut s = one.clone();
                    s.session = format!("s{i}");
                    s.reaction_windows.as_mut().unwrap().groups[head_ix].value += bump[i];
                    s
                })
                .collect();
            r
        };
        let evals = [
            with_sessions(Kind::Dram, Variant::Tcn, 3.0, [0.0, 0.2, -0.1]),
            with_sessions(Kind::HumanMonadic, Variant::Tcn, 3.0, [0.3, 0.4, 0.35]),
            with_sessions(Kind::HumanMonadic, Variant::Lstm, 3.0, [0.3, 0.4, 0.35]),
            with_sessions(Kind::Dram, Variant::Lstm, 3.0, [0.3, 0.4, 0.35]),
        ];
        let entries: Vec<TableEntry<'_>> = evals
            .iter()
            .map(|e| {
                let kind = Kind::from_name(e.forecaster.kind.as_deref().unwrap()).unwrap();
                let variant = Variant::from_name(e.forecaster.variant.as_deref().unwrap()).unwrap();
                TableEntry { kind, variant, eval: e, reaction: None, drift: None }
            })
            .collect();
        let rt = reaction_table(&entries, &TableOptions::default()).unwrap();
        let row = |label: &str| rt.rows.iter().find(|r| r.label == label).unwrap();
        let h = 3.0 + head_ix as f64 / 10.0;
        let want = paired_t_test(&[h + 0.3, h + 0.4, h + 0.35], &[h, h + 0.2, h - 0.1]).unwrap();
        assert_eq!(row("Human monadic (TCN)").head_ape_in_reactions_t_test.as_ref(), Some(&want));
        assert!(want.mean_diff > 0.0 && want.p_value > 0.0 && want.p_value < 1.0, "{want:?}");
        // DRAM (TCN) itself and the LSTM rows are not tested.
        for label in ["DRAM (TCN)", "DRAM (LSTM)", "Human monadic (LSTM)"] {
            assert_eq!(row(label).head_ape_in_reactions_t_test, None, "{label}");
        }
        let md = rt.to_markdown();
        let line = md.lines().find(|l| l.starts_with("| Human monadic (TCN) |")).unwrap();
        assert!(line.contains(&format!(" | {:.3} | ", want.p_value)), "{line}");
        // Without DRAM (TCN) there is nothing to test against.
        let rt = reaction_table(&entries[1..], &TableOptions::default()).unwrap();
        assert!(rt.rows.iter().all(|r| r.head_ape_in_reactions_t_test.is_none()));
    }
}
