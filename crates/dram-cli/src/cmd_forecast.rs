//! `dram forecast` and `dram grad`.

use crate::sessions::{Session, load};
use dram_data::npy::{self, Array2};
use dram_model::{ForecastMode, Model};
use std::path::Path;

pub(crate) fn load_model(path: &Path) -> Result<Model, String> {
    Ok(Model::load(path).map_err(|e| e.to_string())?.model)
}

/// Checks that a session fits a model: audio dimension, joints, frame rate.
pub(crate) fn check_fit(model: &Model, s: &impl Session, model_path: &Path) -> Result<(), String> {
    match fit_ratio(model, s, model_path)? {
        1 => Ok(()),
        _ => Err(rate_error(model, s, model_path)),
    }
}

fn rate_error(model: &Model, s: &impl Session, model_path: &Path) -> String {
    let c = model.config();
    format!(
        "{}: the session is at {} fps, the model {} at {} fps; re-import it with --fps {}",
        s.dir().display(),
        s.fps(),
        model_path.display(),
        c.fps,
        c.fps
    )
}

/// The forecast of `streams` (at `ratio` times the model's rate, see
/// [`fit_ratio`]): the model's own at ratio 1, else drawn at the streams'
/// rate (`dram_eval::ClockedForecaster`).
pub(crate) fn forecast_drawn(
    model: &Model,
    ratio: usize,
    streams: &dram_model::SessionStreams<'_>,
    mode: ForecastMode,
    renormalize: bool,
) -> Result<dram_model::Forecast, String> {
    use dram_eval::Forecaster;
    let inner = dram_eval::ModelForecaster::new(model, renormalize);
    let f = if ratio > 1 {
        dram_eval::ClockedForecaster { inner, ratio }.forecast(streams, mode)
    } else {
        inner.forecast(streams, mode)
    };
    f.map_err(|e| e.to_string())
}

/// Sessions at `fps` for a model at `model_fps`: 1 at its rate, the whole
/// `r >= 2` at `r` times it, else `None`.
pub(crate) fn rate_ratio(model_fps: f64, fps: f64) -> Option<usize> {
    if (fps - model_fps).abs() <= 1e-6 * model_fps { Some(1) } else { dram_eval::clock_ratio(model_fps, fps) }
}

/// Checks that the model can run on `s` (audio width, joints) and returns
/// how many session frames make one model frame: 1 at the model's rate, a
/// whole `r >= 2` at `r` times it (the forecast is then drawn at the
/// session's rate, see `dram_eval::ClockedForecaster`).
pub(crate) fn fit_ratio(model: &Model, s: &impl Session, model_path: &Path) -> Result<usize, String> {
    let c = model.config();
    if s.audio_dim() != c.a {
        return Err(format!(
            "{}: audio features have {} dimensions, but the model {} reads {}",
            s.dir().display(),
            s.audio_dim(),
            model_path.display(),
            c.a
        ));
    }
    if s.joints() != c.joints {
        return Err(format!(
            "{}: its joints are not the joints the model {} was trained on",
            s.dir().display(),
            model_path.display()
        ));
    }
    rate_ratio(c.fps, s.fps()).ok_or_else(|| {
        format!(
            "{} (or at a whole multiple of {} fps, to draw the forecast at that rate)",
            rate_error(model, s, model_path),
            c.fps
        )
    })
}

pub(crate) fn main(a: &crate::ForecastArgs) -> Result<(), String> {
    let model = load_model(&a.model)?;
    let s = load(&a.session)?;
    let ratio = fit_ratio(&model, &s, &a.model)?;
    let mode = if a.teacher_forced {
        ForecastMode::TeacherForced
    } else {
        ForecastMode::Autoregressive { seed_frames: a.seed_frames }
    };
    if let ForecastMode::Autoregressive { seed_frames } = mode
        && seed_frames >= s.s.frames()
    {
        return Err(format!(
            "{}: the session has {} frames, fewer than --seed-frames {seed_frames}",
            s.dir().display(),
            s.s.frames()
        ));
    }
    crate::sessions::refuse_session_dir(&a.out)?;
    // The output paths, the rig and its map are checked before anything
    // runs or is written; if a write fails, the files written are removed.
    crate::outputs::check_dir("--out", &a.out)?;
    // Nor one of its inputs: the model, the session and the recordings it
    // came from, the rig and its map.
    use crate::outputs::{Input, not_an_input};
    let mut inputs = vec![Input::file("model --model", &a.model)];
    inputs.extend(crate::sessions::session_inputs("--session", &s));
    inputs.extend(a.bvh_onto.as_deref().map(|r| Input::file("rig --bvh-onto", r)));
    inputs.extend(
        a.joint_map.as_deref().map(Path::new).filter(|m| m.is_file()).map(|m| Input::file("joint map --joint-map", m)),
    );
    crate::outputs::dir_not_an_input("--out", &a.out, &inputs, false)?;
    const WRITTEN: [&str; 4] = ["avatar_pose.npy", "delta.npy", "monadic_pose.npy", "dyadic_pose.npy"];
    for name in WRITTEN {
        not_an_input("--out", &a.out.join(name), &inputs)?;
    }
    if let Some(bvh) = &a.bvh {
        crate::outputs::check_file_in("--bvh", bvh, &a.out)?;
        not_an_input("--bvh", bvh, &inputs)?;
        // Nor one of the arrays it writes in --out (or removes there as an
        // earlier forecast's), nor the --out directory itself.
        crate::outputs::not_the_dir("--bvh", bvh, "--out", &a.out)?;
        let names: Vec<(String, std::path::PathBuf)> =
            WRITTEN.iter().map(|n| (format!("{n} of the --out"), a.out.join(n))).collect();
        let mut all: Vec<(&str, &Path)> = names.iter().map(|(n, p)| (n.as_str(), p.as_path())).collect();
        all.push(("--bvh", bvh));
        crate::outputs::distinct(&all)?;
    }
    let rig = a.bvh_onto.as_deref().map(|r| rig_map(&s, r, a.joint_map.as_deref())).transpose()?;
    let f = forecast_drawn(&model, ratio, &s.streams(), mode, !a.raw_feedback)?;
    crate::interrupt::check()?;
    let mut out = crate::outputs::Outputs::default();
    out.create_dir("--out", &a.out)?;
    let (t, p) = (s.s.frames(), model.config().p);
    let npy = |name: &str, v: &[f32]| -> (std::path::PathBuf, Result<Array2, String>) {
        (a.out.join(name), Array2::new(t, p, v.to_vec()).map_err(|e| e.to_string()))
    };
    let mut arrays = vec![npy("avatar_pose.npy", &f.pose)];
    if let Some(d) = &f.delta {
        arrays.push(npy("delta.npy", d));
    }
    if let Some(n) = &f.networks {
        arrays.push(npy("monadic_pose.npy", &n.monadic));
        arrays.push(npy("dyadic_pose.npy", &n.dyadic));
    }
    for (path, arr) in arrays {
        // Ctrl-C between the files: those written are removed (`Outputs`).
        crate::interrupt::check()?;
        let arr = arr?;
        out.write(&path, |p| npy::write(p, &arr).map_err(|e| e.to_string()))?;
    }
    if let Some(bvh) = &a.bvh {
        out.write(bvh, |p| match &rig {
            Some((template, map)) => write_bvh_onto(&s, &f.pose, template, map, p),
            None => write_bvh(&s, &f.pose, p),
        })?;
    }
    // What an earlier forecast into this directory left and this model does
    // not write (delta.npy of DRAM before a baseline's forecast) would be
    // read as this forecast's (`dram render --forecast`).
    for stale in ["delta.npy", "monadic_pose.npy", "dyadic_pose.npy"] {
        let path = a.out.join(stale);
        let wrote = match stale {
            "delta.npy" => f.delta.is_some(),
            _ => f.networks.is_some(),
        };
        if !wrote && path.is_file() {
            std::fs::remove_file(&path)
                .map_err(|e| format!("{}: an earlier forecast's, not removed: {e}", path.display()))?;
        }
    }
    out.keep();
    let summary = serde_json::json!({
        "frames": t, "first_forecast": f.first_forecast, "mode": if a.teacher_forced { "teacher_forced" } else { "autoregressive" },
        "avatar_pose": a.out.join("avatar_pose.npy"), "delta": f.delta.as_ref().map(|_| a.out.join("delta.npy")),
        "monadic_pose": f.networks.as_ref().map(|_| a.out.join("monadic_pose.npy")),
        "dyadic_pose": f.networks.as_ref().map(|_| a.out.join("dyadic_pose.npy")),
        "bvh": a.bvh, "bvh_onto": a.bvh_onto, "fps": s.fps(), "model_fps": model.config().fps,
    });
    if a.json {
        println!("{summary}");
    } else {
        println!(
            "forecast {} frames of {} (first forecast at frame {}{}): {}{}{}",
            t,
            s.name,
            f.first_forecast,
            if ratio > 1 {
                format!(
                    "; the model runs at {} fps on one frame in {}, drawn at the session's {} fps",
                    model.config().fps,
                    ratio,
                    s.fps()
                )
            } else {
                String::new()
            },
            a.out.join("avatar_pose.npy").display(),
            if f.delta.is_some() { format!(", {}", a.out.join("delta.npy").display()) } else { String::new() },
            if f.networks.is_some() {
                format!(
                    ", the networks' own forecasts {} and {}",
                    a.out.join("monadic_pose.npy").display(),
                    a.out.join("dyadic_pose.npy").display()
                )
            } else {
                String::new()
            }
        );
    }
    Ok(())
}

/// `dram grad`: the teacher-forced loss of a session and every parameter's gradient.
pub(crate) fn grad(a: &crate::GradArgs) -> Result<(), String> {
    let model = load_model(&a.model)?;
    let s = load(&a.session)?;
    check_fit(&model, &s, &a.model)?;
    crate::outputs::check_file("--out", &a.out)?;
    let inputs = [
        crate::outputs::Input::file("model --model", &a.model),
        crate::outputs::Input::dir("session --session", &s.dir),
    ];
    crate::outputs::not_an_input("--out", &a.out, &inputs)?;
    let (loss, grads) = model.session_loss_and_grad(dram_model::kernels(), &s.streams()).map_err(|e| e.to_string())?;
    let tensors: Vec<dram_model::safetensors::TensorRef<'_>> = model
        .layout()
        .tensors()
        .iter()
        .map(|t| dram_model::safetensors::TensorRef { name: &t.name, shape: &t.shape, data: &grads[t.range()] })
        .collect();
    let meta = vec![("loss".to_string(), format!("{loss:?}"))];
    let bytes = dram_model::safetensors::serialize(&tensors, &meta)?;
    dram_model::atomic_write(&a.out, &bytes).map_err(|e| e.to_string())?;
    println!("{}", serde_json::json!({ "loss": loss }));
    Ok(())
}

/// Writes poses `[T, p]` as a BVH on the session's skeleton (from its
/// `meta.json`), which Blender and game engines import.
pub(crate) fn write_bvh(s: &crate::sessions::Loaded, poses: &[f32], path: &Path) -> Result<(), String> {
    let skel = s.s.meta.skeleton.as_ref().ok_or_else(|| {
        format!("{}: meta.json has no skeleton, so there is nothing to write a BVH on (import the session with `dram import`)", s.dir.display())
    })?;
    let mut q = poses.to_vec();
    dram_data::fk::normalize_poses(&mut q);
    let bvh = dram_data::retarget::model_bvh(skel, &q, s.fps(), &dram_data::retarget::ModelBvhOptions::default())
        .map_err(|e| e.to_string())?;
    dram_data::bvh::write(path, &bvh, 4).map_err(|e| e.to_string())
}

/// Reads the BVH `rig` and maps the model joints onto it: with `joint_map`
/// (a built-in name or a JSON map file) if given; else onto the joints the
/// session was imported from (its `meta.json` source), if the rig has them
/// all; else with the first built-in map that fits. Errors name the rig.
pub(crate) fn rig_map(
    s: &crate::sessions::Loaded,
    rig: &Path,
    joint_map: Option<&str>,
) -> Result<(dram_data::bvh::Bvh, dram_data::jointmap::ResolvedMap), String> {
    use dram_data::jointmap::{JointMap, MapChoice, resolve};
    let template = dram_data::bvh::read(rig).map_err(|e| e.to_string())?;
    let source = s.s.meta.extra.get("source");
    let cm_per_unit = source.and_then(|v| v["cm_per_unit"].as_f64()).filter(|c| *c > 0.0).unwrap_or(1.0);
    let choice = match joint_map {
        Some(m) => crate::cmd_data::map_choice(m)?,
        None => {
            let recorded: Option<Vec<Vec<String>>> = source
                .and_then(|v| v["avatar"]["source_joints"].as_array())
                .filter(|a| a.len() == dram_data::MODEL_JOINTS.len())
                .and_then(|a| a.iter().map(|n| n.as_str().map(|n| vec![n.to_string()])).collect());
            let has_all = |names: &[Vec<String>]| names.iter().all(|n| template.joints.iter().any(|j| j.name == n[0]));
            match recorded.filter(|r| has_all(r)) {
                Some(joints) => MapChoice::Custom(JointMap {
                    name: "the session's source joints".into(),
                    joints,
                    tips: Default::default(),
                }),
                None => MapChoice::Auto,
            }
        }
    };
    let map = resolve(&template, &choice, cm_per_unit).map_err(|e| match joint_map {
        Some(m) => format!(
            "{}; --joint-map {m} does not fit this rig: give one that does (a built-in name or a JSON map file), or leave it out",
            e.at(rig)
        ),
        None => e.at(rig).to_string(),
    })?;
    Ok((template, map))
}

/// Writes poses `[T, p]` as a BVH on `template`'s skeleton through `map`
/// (from [`rig_map`]): each model joint's rotation goes to the joint the map
/// names, every other channel keeps the template's first frame (see
/// `dram_data::retarget::retarget_bvh`).
pub(crate) fn write_bvh_onto(
    s: &crate::sessions::Loaded,
    poses: &[f32],
    template: &dram_data::bvh::Bvh,
    map: &dram_data::jointmap::ResolvedMap,
    path: &Path,
) -> Result<(), String> {
    let mut q = poses.to_vec();
    dram_data::fk::normalize_poses(&mut q);
    let bvh = dram_data::retarget::retarget_bvh(template, map, &q, s.fps()).map_err(|e| e.to_string())?;
    dram_data::bvh::write(path, &bvh, 4).map_err(|e| e.to_string())
}
