//! End to end on generated conversations: synthesise and import three
//! 40-second takes, evaluate the 14 tiny untrained models with every report
//! (forecast evaluation, drift, probes with the swap test), assemble Table 1,
//! the reaction table and Figure 6.

use std::sync::OnceLock;

use dram_data::events::{Cause, EventType, Role};
use dram_data::featurize::LogEnergy;
use dram_data::import::{ImportOptions, ImportSource, import_dataset};
use dram_data::session::{FeatureSession, read_session};
use dram_data::synth::{SynthConfig, generate};
use dram_eval::drift::{DriftOptions, drift};
use dram_eval::eval::{EvalMode, EvalOptions, evaluate};
use dram_eval::forecaster::{HoldLastPose, ModelForecaster, Recording};
use dram_eval::reaction::{ReactionOptions, plan_probes, reaction_score};
use dram_eval::session::SessionRef;
use dram_eval::table::{TableEntry, TableOptions, figure6, reaction_table, table1};
use dram_model::{Kind, Model, ModelConfig, Normalization, Preset, StatsAccumulator, Variant};

struct Data {
    _dir: tempfile::TempDir,
    sessions: Vec<(String, FeatureSession)>,
}

fn data() -> &'static Data {
    static D: OnceLock<Data> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let raw = dir.path().join("raw");
        // Widely spread nod lags (0.2-0.6 s), so that the lag-averaged
        // response is well below the recording's.
        let mut cfg =
            SynthConfig { seed: 3, sessions: 3, minutes: 40.0 / 60.0, interlocutors: 2, ..SynthConfig::default() };
        cfg.conversation.nod_lag_s = [0.2, 0.6];
        generate(&cfg, &raw).unwrap();
        let out = dir.path().join("features");
        let r = import_dataset(&ImportOptions::new(ImportSource::Directory(raw), &out), &LogEnergy).unwrap();
        let sessions = r
            .sessions
            .iter()
            .map(|s| (s.name.clone(), read_session(&out.join("sessions").join(&s.name)).unwrap()))
            .collect();
        Data { _dir: dir, sessions }
    })
}

fn refs(d: &Data) -> Vec<SessionRef<'_>> {
    d.sessions.iter().map(|(n, s)| SessionRef::new(n, s)).collect()
}

/// A tiny untrained model with the data's normalisation statistics.
fn tiny(kind: Kind, variant: Variant, seed: u64) -> Model {
    let d = data();
    let s0 = &d.sessions[0].1;
    let cfg = ModelConfig::new(kind, variant, Preset::Tiny, 2, s0.meta.joints.clone(), s0.meta.fps).unwrap();
    let mut m = Model::init(cfg, seed).unwrap();
    let mut acc =
        [StatsAccumulator::new(2), StatsAccumulator::new(48), StatsAccumulator::new(2), StatsAccumulator::new(48)];
    for (_, s) in &d.sessions {
        acc[0].add(&s.avatar_audio.data);
        acc[1].add(&s.avatar_pose.data);
        acc[2].add(&s.human_audio.data);
        acc[3].add(&s.human_pose.data);
    }
    m.set_norm(Normalization {
        avatar_audio: acc[0].finish(),
        avatar_pose: acc[1].finish(),
        human_audio: acc[2].finish(),
        human_pose: acc[3].finish(),
    })
    .unwrap();
    m
}

#[test]
fn generated_data_has_reactions_to_probe() {
    let d = data();
    let mut nods = 0;
    for (_, s) in &d.sessions {
        let ev = s.events.as_ref().unwrap();
        nods += ev
            .events
            .iter()
            .filter(|e| e.person == Role::MainAgent && e.kind == EventType::Nod && e.cause == Cause::Interlocutor)
            .count();
    }
    assert!(nods >= 6, "{nods} nods");
    let plan = plan_probes(&refs(d), &ReactionOptions::default()).unwrap();
    let nod_probes = plan.probes.iter().filter(|p| p.response_type == EventType::Nod).count();
    assert!(nod_probes >= 4, "{nod_probes} nod probes of {nods}");
    assert!(plan.probes.iter().all(|p| p.control.is_some()), "every probe finds a quiet control time");
    assert!(plan.probes.iter().filter(|p| p.swap.is_some()).count() * 2 >= plan.probes.len());
}

#[test]
fn recording_scores_about_one_and_a_still_pose_zero() {
    let d = data();
    let ss = refs(d);
    let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
    let rec = reaction_score(&Recording, &ss, &plan).unwrap();
    let nod = rec.response(EventType::Nod).unwrap();
    assert_eq!(nod.react_cause, Some(1.0));
    let r = nod.react.unwrap();
    eprintln!("recording: nod REACT {r:.4} (control {:?}), overall {:?}", nod.react_control, rec.overall.react);
    for t in &rec.by_response {
        eprintln!("  {:?}: {:?}", t.response_type, t.scores);
    }
    for t in &rec.by_cause {
        eprintln!(
            "  {:?} <- {:?}: probes {} react {:?}",
            t.response_type, t.cause_type, t.scores.probes, t.scores.react
        );
    }
    eprintln!("  skipped {:?}", rec.skipped);
    assert!((r - 1.0).abs() < 0.1, "recording REACT {r}");
    assert!((rec.overall.react.unwrap() - 1.0).abs() < 0.15, "{:?}", rec.overall);
    assert_eq!(rec.overall.swap, Some(0.0));
    // The generator draws each nod's lag (0.2-0.6 s) at random: a nod
    // averaged over the other nods' lags matches it only in part.
    let m = nod.lag_averaged.unwrap();
    eprintln!("lag-averaged nods: REACT {m:.3}, swap {:?}", nod.lag_averaged_swap);
    assert!(m > 0.2 && m < 0.9, "lag-averaged REACT {m}");
    let still = reaction_score(&HoldLastPose, &ss, &plan).unwrap();
    assert_eq!(still.response(EventType::Nod).unwrap().lag_averaged, Some(m));
    assert_eq!(still.overall.react, Some(0.0));
    assert_eq!(still.overall.swap, Some(0.0));
}

#[test]
fn evaluations_are_deterministic_and_check_the_model() {
    let d = data();
    let ss = refs(d);
    let m = tiny(Kind::Dram, Variant::Tcn, 1);
    let f = ModelForecaster::new(&m, true);
    let opts = EvalOptions::default();
    let a = evaluate(&f, &ss, &opts).unwrap();
    let b = evaluate(&f, &ss, &opts).unwrap();
    assert_eq!(a, b);
    let ar = a.mode(EvalMode::Autoregressive).unwrap();
    assert_eq!(ar.sessions.len(), 3);
    assert_eq!(ar.sessions[0].first_forecast, 90);
    assert_eq!(ar.sessions[0].frame_ape_cm.len(), 3600 - 90);
    let delta = ar.delta.as_ref().unwrap();
    assert!(delta.pooled.n == 3 * (3600 - 90) && delta.pooled.mean > 0.0 && delta.pooled.mean < 1.0);
    assert!(ar.auc(None).unwrap().auc.auc.is_some());
    assert!(ar.auc(Some(EventType::Nod)).unwrap().auc.positives > 0);
    let other = Model::init(
        ModelConfig::new(Kind::Dram, Variant::Tcn, Preset::Tiny, 2, d.sessions[0].1.meta.joints.clone(), 30.0).unwrap(),
        1,
    )
    .unwrap();
    let e = evaluate(&ModelForecaster::new(&other, true), &ss, &opts).unwrap_err().to_string();
    assert!(e.contains(&d.sessions[0].0) && e.contains("fps"), "{e}");
}

#[test]
fn every_report_for_the_fourteen_tiny_models() {
    let d = data();
    let ss = refs(d);
    let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
    let eval_opts = EvalOptions::default();
    let drift_opts = DriftOptions::default();
    let mut models = Vec::new();
    for (i, kind) in Kind::ALL.iter().enumerate() {
        for variant in [Variant::Tcn, Variant::Lstm] {
            models.push((*kind, variant, tiny(*kind, variant, 10 + i as u64)));
        }
    }
    let mut reports = Vec::new();
    for (kind, variant, m) in &models {
        let f = ModelForecaster::new(m, true);
        let ev = evaluate(&f, &ss, &eval_opts).unwrap();
        let dr = drift(&f, &ss, &drift_opts).unwrap();
        let re = reaction_score(&f, &ss, &plan).unwrap();
        // Kinds that do not read the interlocutor: the swap changes nothing.
        let reads_interlocutor = !matches!(kind, Kind::AvatarAudio | Kind::AvatarMonadic);
        let swap = re.overall.swap.unwrap();
        if reads_interlocutor {
            assert!(swap != 0.0, "{kind} {variant} reads the interlocutor");
        } else {
            assert_eq!(swap, 0.0, "{kind} {variant}");
        }
        assert_eq!(re.overall.auc.is_some(), *kind == Kind::Dram, "{kind} {variant}");
        assert_eq!(ev.modes[0].delta.is_some(), *kind == Kind::Dram);
        let h60 = dr.horizon(60.0).unwrap();
        assert_eq!(h60.covered_s, 39.0);
        assert_eq!(h60.windows.len(), 3);
        assert_eq!(h60.model.bins.len(), 39);
        reports.push((*kind, *variant, ev, dr, re));
    }
    let entries: Vec<TableEntry<'_>> = reports
        .iter()
        .map(|(k, v, ev, dr, re)| TableEntry { kind: *k, variant: *v, eval: ev, reaction: Some(re), drift: Some(dr) })
        .collect();
    let topts = TableOptions::default();
    let t = table1(&entries, &topts).unwrap();
    assert_eq!(t.sections.iter().map(|s| s.rows.len()).sum::<usize>(), 14);
    let tcn_tests = t.sections.iter().flat_map(|s| &s.rows).filter(|r| r.t_test.is_some()).count();
    assert_eq!(tcn_tests, 6);
    let md = t.to_markdown();
    assert_eq!(md.lines().filter(|l| l.starts_with("| ")).count(), 15, "{md}");
    let rt = reaction_table(&entries, &topts).unwrap();
    assert_eq!(rt.rows.len(), 17);
    // The networks' own head APE inside the windows: for the two kinds that
    // mix or keep `zd`, from their reports; empty for the others.
    for row in rt.rows.iter().filter(|r| r.kind.is_some()) {
        let (kind, _, ev, _, _) = reports
            .iter()
            .find(|(k, v, ..)| row.kind.as_deref() == Some(k.name()) && row.variant.as_deref() == Some(v.name()))
            .unwrap();
        let n = ev.modes[0].networks.as_ref();
        let head = |w: Option<&dram_eval::ApeSummary>| w.and_then(|a| a.group(dram_data::skeleton::Group::Head));
        let want = (head(n.and_then(|n| n.monadic_windows.as_ref())), head(n.and_then(|n| n.dyadic_windows.as_ref())));
        assert_eq!((row.head_ape_in_reactions_monadic_cm, row.head_ape_in_reactions_dyadic_cm), want, "{}", row.label);
        let has = matches!(kind, Kind::Dram | Kind::DramNoAttention);
        assert_eq!(want.0.is_some() && want.1.is_some(), has, "{}", row.label);
        // How much of the mirrored posture shifts it keeps, from its report.
        let mirror = ev.modes[0]
            .event_locked
            .iter()
            .find(|c| c.event_type == EventType::PostureShift && c.cause == dram_data::events::Cause::Interlocutor)
            .and_then(|c| c.at(3.0));
        assert_eq!(row.mirror_kept_3s_cm, mirror.map(|m| m.1), "{}", row.label);
        assert_eq!(rt.mirror_kept_3s_recording_cm, mirror.map(|m| m.0), "{}", row.label);
        assert!(mirror.is_some(), "{}: the test sessions have mirrors with 3 s after them", row.label);
    }
    assert!(rt.response_types.contains(&EventType::Nod));
    let lag_row = &rt.rows[14];
    assert_eq!(lag_row.label, "Lag-averaged response");
    let first = entries[0].reaction.unwrap();
    assert_eq!(
        lag_row.react,
        rt.response_types.iter().map(|&t| first.response(t).unwrap().lag_averaged).collect::<Vec<_>>()
    );
    let mean_row = &rt.rows[15];
    assert_eq!(mean_row.label, "Mean response");
    assert_eq!(
        mean_row.swap,
        rt.response_types.iter().map(|&t| first.response(t).unwrap().mean_response_swap).collect::<Vec<_>>()
    );
    let fig = figure6(&entries, Variant::Tcn, EvalMode::Autoregressive).unwrap();
    assert_eq!(fig.series.len(), 3);
    let svg = fig.to_svg();
    assert_eq!(svg.matches("<polyline").count(), 3);
    eprintln!("{md}\n{}", rt.to_markdown());
    // The JSON forms carry the same numbers.
    let j = t.to_json();
    let avg = j["sections"][3]["rows"][0]["ape_cm"][0].as_f64().unwrap();
    assert_eq!(avg, t.sections[3].rows[0].ape_cm[0].unwrap());
    assert!(rt.to_json()["rows"].as_array().unwrap().len() == 17);
}

/// Sessions served a range of rows at a time (as the CLI reads them from
/// files), recording every range asked for.
struct RowSource<'a> {
    d: &'a Data,
    headers: Vec<FeatureSession>,
    asked: std::sync::Mutex<Vec<(usize, usize, usize)>>,
}

impl<'a> RowSource<'a> {
    fn new(d: &'a Data) -> RowSource<'a> {
        let headers =
            d.sessions.iter().map(|(_, s)| FeatureSession { events: s.events.clone(), ..rows_of(s, 0, 0) }).collect();
        RowSource { d, headers, asked: std::sync::Mutex::new(Vec::new()) }
    }
}

fn rows_of(s: &FeatureSession, start: usize, end: usize) -> FeatureSession {
    let cut = |a: &dram_data::npy::Array2| dram_data::npy::Array2 {
        rows: end - start,
        cols: a.cols,
        data: a.data[start * a.cols..end * a.cols].to_vec(),
    };
    FeatureSession {
        avatar_audio: cut(&s.avatar_audio),
        avatar_pose: cut(&s.avatar_pose),
        human_audio: cut(&s.human_audio),
        human_pose: cut(&s.human_pose),
        meta: s.meta.clone(),
        events: None,
    }
}

impl dram_eval::SessionSource for RowSource<'_> {
    fn count(&self) -> usize {
        self.d.sessions.len()
    }

    fn header(&self, i: usize) -> SessionRef<'_> {
        SessionRef::header(&self.d.sessions[i].0, &self.headers[i], self.d.sessions[i].1.frames())
    }

    fn rows(&self, i: usize, start: usize, end: usize) -> Result<dram_eval::Rows<'_>, dram_eval::EvalError> {
        let (name, s) = &self.d.sessions[i];
        let end = end.min(s.frames());
        let start = start.min(end);
        self.asked.lock().unwrap().push((i, start, end));
        Ok(dram_eval::Rows::Owned { name, data: Box::new(rows_of(s, start, end)), offset: start, frames: s.frames() })
    }
}

#[test]
fn sessions_read_a_range_of_rows_at_a_time_give_the_same_reports() {
    let d = data();
    let ss = refs(d);
    let plan = plan_probes(&ss, &ReactionOptions::default()).unwrap();
    let longest = d.sessions.iter().map(|s| s.1.frames()).max().unwrap();
    for variant in [Variant::Tcn, Variant::Lstm] {
        let m = tiny(Kind::Dram, variant, 5);
        let f = ModelForecaster::new(&m, true);
        let src = RowSource::new(d);
        assert_eq!(plan_probes(&src, &ReactionOptions::default()).unwrap(), plan);
        assert!(src.asked.lock().unwrap().is_empty(), "planning reads headers only");
        // Whole sessions for the evaluation, each read once per mode.
        let opts = EvalOptions::default();
        assert_eq!(json(&evaluate(&f, &src, &opts).unwrap()), json(&evaluate(&f, &ss, &opts).unwrap()));
        let mut asked = std::mem::take(&mut *src.asked.lock().unwrap());
        asked.sort();
        let whole: Vec<_> = d.sessions.iter().enumerate().flat_map(|(i, s)| [(i, 0, s.1.frames()); 2]).collect();
        assert_eq!(asked, whole);
        // Drift: one read per window.
        let dopts = DriftOptions { horizons_s: vec![10.0, 60.0], ..DriftOptions::default() };
        assert_eq!(json(&drift(&f, &src, &dopts).unwrap()), json(&drift(&f, &ss, &dopts).unwrap()));
        let asked = std::mem::take(&mut *src.asked.lock().unwrap());
        assert!(asked.iter().filter(|a| a.2 - a.1 < longest).count() >= 6, "{asked:?}");
        // Probes: the clips, their controls and the donors' rows only.
        assert_eq!(json(&reaction_score(&f, &src, &plan).unwrap()), json(&reaction_score(&f, &ss, &plan).unwrap()));
        let asked = std::mem::take(&mut *src.asked.lock().unwrap());
        assert!(asked.len() >= plan.probes.len() * 2, "{} reads for {} probes", asked.len(), plan.probes.len());
        let most = asked.iter().map(|a| a.2 - a.1).max().unwrap();
        assert!(most * 4 < longest, "a probe read {most} of {longest} frames");
    }
}

fn json<T: serde::Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap()
}
