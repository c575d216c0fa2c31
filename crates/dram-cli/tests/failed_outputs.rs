//! A command that fails midway leaves none of its outputs (`dram forecast`,
//! `dram render`, `dram features`, `dram grad`): an output path that cannot
//! be written is refused before anything runs, naming its option, and if a
//! write fails after others succeeded, those are removed again; a failed
//! `dram import` removes the parent directories of `--out` it created. A forecast
//! into the directory of an earlier one leaves none of the earlier files
//! this model does not write. `dram train` and `dram eval` check their
//! output paths first too; a `dram table` that fails records no settings a
//! mended run would be refused by, and writes none of its tables; a table
//! run again with fewer variants leaves no figure of the table it replaced
//! (its models and evaluations stay); a `dram demo` that fails leaves
//! nothing, and gives back the demo `--force` was replacing.

mod common;

use common::{TINY_TRAINING, dram, forecast, ok, small_dataset, tiny_table};
use std::path::{Path, PathBuf};

/// Runs `dram args`, expects it to fail, and returns its stderr.
fn fails(args: &[&dyn AsRef<std::ffi::OsStr>]) -> String {
    let mut cmd = dram();
    for a in args {
        cmd.arg(a);
    }
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{cmd:?}: {err}");
    err
}

/// The names in `dir` (none if it does not exist).
fn names(dir: &Path) -> Vec<String> {
    let Ok(rd) = std::fs::read_dir(dir) else { return vec![] };
    let mut v: Vec<String> = rd.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

fn train(data: &Path, kind: &str, out: &Path) {
    ok(dram().args(["train", "--sessions"]).arg(data).args(["--kind", kind]).args(TINY_TRAINING).arg("--out").arg(out));
}

struct Fixture {
    dir: tempfile::TempDir,
    data: PathBuf,
    session: PathBuf,
    model: PathBuf,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path(), 6, "data", 30.0);
    let session = std::fs::read_dir(data.join("sessions")).unwrap().map(|e| e.unwrap().path()).min().unwrap();
    let model = dir.path().join("dram.st");
    train(&data, "dram", &model);
    Fixture { dir, data, session, model }
}

#[test]
fn a_forecast_that_fails_midway_leaves_no_output_directory() {
    let f = fixture();
    let d = f.dir.path();
    let base: Vec<&dyn AsRef<std::ffi::OsStr>> =
        vec![&"forecast", &"--model", &f.model, &"--session", &f.session, &"--out"];
    // --bvh in a directory that does not exist: refused before the forecast
    // runs (it wrote the four .npy files, then failed).
    let out = d.join("fc_missing");
    let bvh = d.join("no/such/dir/fc.bvh");
    let mut a = base.clone();
    a.extend([&out as &dyn AsRef<std::ffi::OsStr>, &"--bvh", &bvh]);
    let err = fails(&a);
    assert!(err.contains("--bvh") && err.contains("no/such/dir") && err.contains("does not exist"), "{err}");
    assert_eq!(names(&out), Vec::<String>::new(), "{}", out.display());
    // --bvh a directory.
    let mut a = base.clone();
    a.extend([&out as &dyn AsRef<std::ffi::OsStr>, &"--bvh", &d]);
    let err = fails(&a);
    assert!(err.contains("--bvh") && err.contains("is a directory"), "{err}");
    assert!(!out.exists());
    // A write that fails after the checks (nothing can be created in /proc):
    // the .npy files already written go again, and so does the directory
    // the command created; a directory that existed stays, with what else
    // it held.
    if Path::new("/proc/self").is_dir() {
        let bvh = Path::new("/proc/dram-fc.bvh");
        let mut a = base.clone();
        a.extend([&out as &dyn AsRef<std::ffi::OsStr>, &"--bvh", &bvh]);
        let err = fails(&a);
        assert!(err.contains("/proc/dram-fc.bvh"), "{err}");
        assert!(!out.exists(), "{:?}", names(&out));
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("notes.txt"), "mine").unwrap();
        fails(&a);
        assert_eq!(names(&out), ["notes.txt"]);
    }
    // A forecast by a model without delta or networks into the directory of
    // a DRAM forecast: none of DRAM's files stay to be read as its own.
    let fc = d.join("fc");
    forecast(&f.model, &f.session, &fc, &[]);
    assert_eq!(names(&fc), ["avatar_pose.npy", "delta.npy", "dyadic_pose.npy", "monadic_pose.npy"]);
    let baseline = d.join("monadic.st");
    train(&f.data, "avatar_monadic", &baseline);
    let j = forecast(&baseline, &f.session, &fc, &[]);
    assert!(j["delta"].is_null());
    assert_eq!(names(&fc), ["avatar_pose.npy"]);
}

#[test]
fn render_features_and_grad_that_fail_midway_leave_no_outputs() {
    let f = fixture();
    let d = f.dir.path();
    // render: an --svg that cannot be written, after the player and the GIF
    // would be (they were left behind).
    let (html, gif) = (d.join("player.html"), d.join("clip.gif"));
    let render = |svg: &Path| {
        fails(&[
            &"render",
            &"--model",
            &f.model,
            &"--session",
            &f.session,
            &"--out",
            &html,
            &"--gif",
            &gif,
            &"--svg",
            &svg,
        ])
    };
    let err = render(&d.join("no/strip.svg"));
    assert!(err.contains("--svg") && err.contains("does not exist"), "{err}");
    if Path::new("/proc/self").is_dir() {
        let err = render(Path::new("/proc/dram-strip.svg"));
        assert!(err.contains("dram-strip.svg"), "{err}");
    }
    assert!(!html.exists() && !gif.exists());
    // features: a --csv that cannot be written, after the .npy.
    let wav = std::fs::read_dir(d.join("synth"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "wav"))
        .unwrap();
    let npy = d.join("talk.npy");
    let err = fails(&[&"features", &"--wav", &wav, &"--out", &npy, &"--csv", &d.join("no/talk.csv")]);
    assert!(err.contains("--csv") && err.contains("does not exist"), "{err}");
    if Path::new("/proc/self").is_dir() {
        fails(&[&"features", &"--wav", &wav, &"--out", &npy, &"--csv", &"/proc/dram-talk.csv"]);
    }
    assert!(!npy.exists());
    // grad: refused before the gradient is computed.
    let err = fails(&[&"grad", &"--model", &f.model, &"--session", &f.session, &"--out", &d]);
    assert!(err.contains("--out") && err.contains("is a directory"), "{err}");
}

#[test]
fn train_and_eval_refuse_a_bad_output_before_they_run() {
    let f = fixture();
    let d = f.dir.path();
    let train = |out: &Path, extra: &[&dyn AsRef<std::ffi::OsStr>]| {
        let mut a: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&"train", &"--sessions", &f.data, &"--kind", &"dram"];
        a.extend(TINY_TRAINING.iter().map(|x| x as &dyn AsRef<std::ffi::OsStr>));
        a.extend([&"--out" as &dyn AsRef<std::ffi::OsStr>, &out]);
        a.extend(extra);
        fails(&a)
    };
    // --out in a directory that does not exist: found when the trained
    // model was saved, after the epoch (and its checkpoint) had run.
    let ckpt = d.join("run.ckpt");
    let err = train(&d.join("no/such/dir/m.st"), &[&"--checkpoint", &ckpt]);
    assert!(err.contains("--out") && err.contains("no/such/dir") && err.contains("does not exist"), "{err}");
    assert!(!ckpt.exists(), "training ran before --out was checked");
    let err = train(d, &[&"--checkpoint", &ckpt]);
    assert!(err.contains("--out") && err.contains("is a directory"), "{err}");
    assert!(!ckpt.exists(), "training ran before --out was checked");
    // A checkpoint in a directory that does not exist: found after the first epoch.
    let err = train(&d.join("m.st"), &[&"--checkpoint", &d.join("no/run.ckpt")]);
    assert!(err.contains("--checkpoint") && err.contains("does not exist"), "{err}");
    assert!(!d.join("m.st").exists());
    // The model saved over the run's own checkpoint (`--out m.ckpt`, whose
    // checkpoint is m.ckpt; or --checkpoint naming --out): a run stopped by
    // --time-limit left a model where its checkpoint was, and could not
    // resume.
    let same = d.join("m.ckpt");
    let err = train(&same, &[]);
    assert!(err.contains("--out") && err.contains("is also the run's checkpoint"), "{err}");
    let err = train(&d.join("m.st"), &[&"--checkpoint", &d.join("./m.st")]);
    assert!(err.contains("is also the run's checkpoint (--checkpoint"), "{err}");
    let err = train(&d.join("m.st"), &[&"--resume", &d.join("m.st")]);
    assert!(err.contains("is also the run's checkpoint (--resume"), "{err}");
    assert!(!same.exists() && !d.join("m.st").exists());
    // eval: --out checked before the evaluation runs, not when the report
    // is written after it.
    let eval = |out: &Path| fails(&[&"eval", &"--model", &f.model, &"--sessions", &f.data, &"--out", &out]);
    let err = eval(&d.join("no/ev.json"));
    assert!(err.contains("--out") && err.contains("ev.json") && err.contains("does not exist"), "{err}");
    let err = eval(d);
    assert!(err.contains("--out") && err.contains("is a directory"), "{err}");
}

#[test]
fn a_table_that_fails_records_no_settings_and_writes_none_of_its_tables() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path(), 6, "data", 30.0);
    let tab = dir.path().join("tab");
    let table = |extra: &[&str]| {
        let mut cmd = tiny_table(&data, &tab, &["tcn"]);
        cmd.args(extra);
        cmd
    };
    // A setting training refuses: the run fails at the first model. Its
    // settings were recorded all the same, and the run with the setting
    // mended was refused as "a table made with other settings".
    let out = table(&["--delta-free-joints", "hips"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("\"hips\""), "{err}");
    assert!(!tab.join("settings.json").exists());
    ok(&mut table(&[]));
    assert!(tab.join("settings.json").is_file());
    // A figure that fails after table.md was written: an evaluation reused
    // at other PCK thresholds (Figure 6 needs one set). table.md was new,
    // beside an earlier run's table.json and pck.svg; now none is written.
    let ev = tab.join("evals/dram_tcn.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&ev).unwrap()).unwrap();
    for m in v["eval"]["modes"].as_array_mut().unwrap() {
        m["pooled"]["pck"]["sigmas"][0] = serde_json::json!(0.011);
    }
    std::fs::write(&ev, serde_json::to_vec(&v).unwrap()).unwrap();
    for t in ["table.md", "table.json", "pck.svg"] {
        std::fs::remove_file(tab.join(t)).unwrap();
    }
    let out = table(&[]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("other PCK thresholds"), "{err}");
    assert_eq!(names(&tab), ["evals", "models", "settings.json"]);
}

#[test]
fn an_import_that_fails_removes_the_directories_it_created() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let synth = d.join("synth");
    ok(dram().args(["synth", "--out"]).arg(&synth).args(["--sessions", "1", "--minutes", "0.05"]));
    // One take whose avatar BVH is no BVH.
    let takes = d.join("takes");
    std::fs::create_dir(&takes).unwrap();
    for e in std::fs::read_dir(&synth).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), takes.join(e.file_name())).unwrap();
    }
    let bvh = std::fs::read_dir(&takes)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with("_main-agent.bvh"))
        .unwrap();
    std::fs::write(&bvh, "HIERARCHY\nnot a skeleton\n").unwrap();
    let import = |out: &Path| {
        let err = fails(&[&"import", &takes, &"--out", &out, &"--features", &"log-energy"]);
        assert!(err.contains("BVH file") && err.contains("_main-agent.bvh"), "{err}");
    };
    // a/ and a/b/ were left behind, empty.
    import(&d.join("a/b/c"));
    assert_eq!(names(d), ["synth", "takes"]);
    // A directory that was there before stays.
    std::fs::create_dir(d.join("a")).unwrap();
    import(&d.join("a/b/c"));
    assert_eq!(names(d), ["a", "synth", "takes"]);
    assert_eq!(names(&d.join("a")), Vec::<String>::new());
}

#[test]
fn a_table_run_again_with_fewer_variants_leaves_no_figure_of_the_table_it_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path(), 6, "data", 30.0);
    let tab = dir.path().join("tab");
    let table = |variants: &[&str]| {
        let mut cmd = tiny_table(&data, &tab, variants);
        let o = cmd.output().unwrap();
        assert!(o.status.success(), "{cmd:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let models = |dir: &str| names(&tab.join(dir));
    table(&["tcn", "lstm"]);
    let (all_models, all_evals) = (models("models"), models("evals"));
    assert_eq!((all_models.len(), all_evals.len()), (14, 14), "{all_models:?} {all_evals:?}");
    let trained: Vec<Vec<u8>> = all_models.iter().map(|m| std::fs::read(tab.join("models").join(m)).unwrap()).collect();
    // Files of the user's beside the table (one named like a figure) stay.
    std::fs::write(tab.join("notes.txt"), "mine").unwrap();
    std::fs::write(tab.join("pck_mine.svg"), "mine").unwrap();
    let table_files = |figures: &[&str]| {
        let mut v: Vec<String> =
            ["evals", "models", "notes.txt", "pck_mine.svg", "settings.json", "table.json", "table.md"]
                .into_iter()
                .chain(figures.iter().copied())
                .map(String::from)
                .collect();
        v.sort();
        v
    };
    assert_eq!(names(&tab), table_files(&["pck.svg", "pck_lstm.svg"]));
    // The TCNs alone: pck_lstm.svg stayed, a figure of no model of table.md.
    let said = table(&["tcn"]);
    assert_eq!(names(&tab), table_files(&["pck.svg"]));
    assert!(said.contains("removed") && said.contains("pck_lstm.svg"), "{said}");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(tab.join("table.json")).unwrap()).unwrap();
    assert_eq!(json["files"], serde_json::json!(["table.md", "table.json", "pck.svg"]));
    assert_eq!(json["models"].as_array().unwrap().len(), 7);
    // The LSTMs' models and evaluations stay, for a run to resume from, and
    // the TCNs' were reused, not trained again.
    assert_eq!((models("models"), models("evals")), (all_models.clone(), all_evals.clone()));
    for (m, bytes) in all_models.iter().zip(&trained) {
        assert_eq!(&std::fs::read(tab.join("models").join(m)).unwrap(), bytes, "{m} trained again");
    }
    // The LSTMs alone: pck.svg goes.
    table(&["lstm"]);
    assert_eq!(names(&tab), table_files(&["pck_lstm.svg"]));
    // A table by a dram before table.json listed its files: its figures
    // are those of the variants of its models.
    table(&["tcn", "lstm"]);
    assert_eq!(names(&tab), table_files(&["pck.svg", "pck_lstm.svg"]));
    let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(tab.join("table.json")).unwrap()).unwrap();
    json.as_object_mut().unwrap().remove("files");
    std::fs::write(tab.join("table.json"), serde_json::to_vec(&json).unwrap()).unwrap();
    table(&["tcn"]);
    assert_eq!(names(&tab), table_files(&["pck.svg"]));
    assert_eq!((models("models"), models("evals")), (all_models, all_evals));
    assert_eq!(std::fs::read_to_string(tab.join("pck_mine.svg")).unwrap(), "mine");
}

#[test]
fn a_demo_that_fails_midway_leaves_nothing_and_gives_back_the_demo_it_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    // At 0.001 fps the import fails (no take is two frames long), after the
    // conversations were generated into synth/.
    let demo = |extra: &[&str]| {
        let mut cmd = dram();
        cmd.args(["demo", "--quick", "-q", "--out"]).arg(&out).args(extra);
        cmd
    };
    let failed = |extra: &[&str]| {
        let o = demo(extra).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("0 frames long at 0.001 fps"), "{err}");
    };
    // Half a demo (synth/ without data/) stayed, which --force then refused
    // to replace as no demo's output.
    failed(&["--fps", "0.001"]);
    assert!(!out.exists(), "{:?}", names(&out));
    // An empty directory given stays, empty.
    std::fs::create_dir(&out).unwrap();
    failed(&["--fps", "0.001"]);
    assert_eq!(names(&out), Vec::<String>::new());
    // An earlier demo that --force replaces comes back as it was when the
    // new one fails (it was deleted first), and goes when the new one is done.
    std::fs::create_dir_all(out.join("synth")).unwrap();
    std::fs::create_dir_all(out.join("data")).unwrap();
    std::fs::write(out.join("table.md"), "the earlier demo's").unwrap();
    failed(&["--fps", "0.001", "--force"]);
    assert_eq!(names(&out), ["data", "synth", "table.md"]);
    assert_eq!(names(&out.join("synth")), Vec::<String>::new());
    assert_eq!(std::fs::read_to_string(out.join("table.md")).unwrap(), "the earlier demo's");
    assert_eq!(names(dir.path()), ["demo"], "the earlier demo is put back where it was");
    ok(&mut demo(&["--force"]));
    assert!(std::fs::read_to_string(out.join("table.md")).unwrap().starts_with("# Table 1"));
    assert!(out.join("player.html").is_file());
    assert_eq!(names(dir.path()), ["demo"], "the earlier demo is removed");
}
