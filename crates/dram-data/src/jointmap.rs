//! Joint maps: which joints of an arbitrary BVH skeleton are the model's 12.
//!
//! A map lists, for each model joint, candidate source joint names (the first
//! one present wins). Names match exactly, or after dropping a namespace
//! prefix up to the last `:` (so `mixamorig:RightArm` and `mixamorig1:RightArm`
//! both match `RightArm`). Source joints between two mapped joints are
//! *skipped*: their rotations are composed into the mapped child, so that each
//! model joint's global rotation equals its source joint's global rotation.
//! Joints above the mapped `spine` (the hips and any root) are composed into
//! `spine`. Model bone offsets are the rest-pose sums of the source offsets
//! along each path; `spine`'s origin is the model origin (root translation is
//! not modelled).
//!
//! Each model joint's reported point (tip) is the origin of its model child
//! (see [`crate::skeleton::MODEL_TIP_CHILD`]); for `head`, `r_wrist` and
//! `l_wrist` it is, in order of preference: a tip joint named by the map,
//! the joint's `End Site`, or the mean of its children's offsets (for a hand
//! with finger roots, about the knuckles).
//!
//! Built-in maps, tried in this order by [`MapChoice::Auto`]:
//! - `dram`: our synthetic skeleton (joint names equal the model names);
//! - `genea`: GENEA 2022/2023 and Talking With Hands (`b_spine0`, `b_spine3`,
//!   `b_neck0`, `b_head`, `b_r_shoulder`, `b_r_arm`, `b_r_forearm`,
//!   `b_r_wrist`, ...), and the GENEA 2020 / Trinity names (`Spine`, `Spine3`,
//!   `Neck`, `Head`, `RightShoulder`, `RightArm`, `RightForeArm`, `RightHand`);
//! - `cmu`: the CMU BVH conversions (`LowerBack`, `Spine1`, `Neck`, `Head`,
//!   `RightShoulder`, ... and the `hip`/`abdomen`/`chest`/`rCollar`/`rShldr`/
//!   `rForeArm`/`rHand` variant);
//! - `mixamo`: Mixamo (`mixamorig:Spine`, `Spine2`, `Neck`, `Head`,
//!   `RightShoulder`, `RightArm`, `RightForeArm`, `RightHand`, head tip
//!   `HeadTop_End`).
//!
//! A user map is a JSON file:
//! `{"name": "my-rig", "joints": {"spine": "Spine", "chest": ["Spine2", "Spine1"], ...all 12...}, "tips": {"head": "HeadTop_End"}}`;
//! values are a name or a list of candidate names; `tips` is optional and
//! accepts only `head`, `r_wrist`, `l_wrist`.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use crate::bvh::Bvh;
use crate::error::{DataError, FileKind};
use crate::quat::{Quat, add3, from_euler, make_continuous};
use crate::skeleton::{MODEL_JOINTS, MODEL_PARENTS, MODEL_TIP_CHILD, Skeleton};

/// The terminal model joints whose tip may be named by a map.
const TIP_JOINTS: [&str; 3] = ["head", "r_wrist", "l_wrist"];

/// A joint map: candidate source names per model joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMap {
    /// The map's name (reported in session metadata).
    pub name: String,
    /// Candidates for each model joint, in [`MODEL_JOINTS`] order.
    pub joints: Vec<Vec<String>>,
    /// Optional tip-joint candidates for `head`, `r_wrist`, `l_wrist`.
    pub tips: BTreeMap<String, Vec<String>>,
}

/// Tip candidates of a built-in map.
type TipList = Vec<(&'static str, Vec<String>)>;

fn list(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

impl JointMap {
    /// The names of the built-in maps, in auto-detection order.
    pub const BUILTIN: [&'static str; 4] = ["dram", "genea", "cmu", "mixamo"];

    /// A built-in map by name.
    pub fn builtin(name: &str) -> Option<JointMap> {
        let (joints, tips): (Vec<Vec<String>>, TipList) = match name {
            "dram" => (MODEL_JOINTS.iter().map(|j| vec![j.to_string()]).collect(), vec![]),
            "genea" => (
                vec![
                    list(&["b_spine0", "Spine"]),
                    list(&["b_spine3", "Spine3"]),
                    list(&["b_neck0", "Neck"]),
                    list(&["b_head", "Head"]),
                    list(&["b_r_shoulder", "RightShoulder"]),
                    list(&["b_r_arm", "RightArm"]),
                    list(&["b_r_forearm", "RightForeArm"]),
                    list(&["b_r_wrist", "b_r_hand", "RightHand"]),
                    list(&["b_l_shoulder", "LeftShoulder"]),
                    list(&["b_l_arm", "LeftArm"]),
                    list(&["b_l_forearm", "LeftForeArm"]),
                    list(&["b_l_wrist", "b_l_hand", "LeftHand"]),
                ],
                vec![("head", list(&["b_head_null", "HeadEnd"]))],
            ),
            "cmu" => (
                vec![
                    list(&["LowerBack", "abdomen"]),
                    list(&["Spine1", "chest"]),
                    list(&["Neck", "neck"]),
                    list(&["Head", "head"]),
                    list(&["RightShoulder", "rCollar"]),
                    list(&["RightArm", "rShldr"]),
                    list(&["RightForeArm", "rForeArm"]),
                    list(&["RightHand", "rHand"]),
                    list(&["LeftShoulder", "lCollar"]),
                    list(&["LeftArm", "lShldr"]),
                    list(&["LeftForeArm", "lForeArm"]),
                    list(&["LeftHand", "lHand"]),
                ],
                vec![],
            ),
            "mixamo" => (
                vec![
                    list(&["Spine"]),
                    list(&["Spine2", "Spine1"]),
                    list(&["Neck"]),
                    list(&["Head"]),
                    list(&["RightShoulder"]),
                    list(&["RightArm"]),
                    list(&["RightForeArm"]),
                    list(&["RightHand"]),
                    list(&["LeftShoulder"]),
                    list(&["LeftArm"]),
                    list(&["LeftForeArm"]),
                    list(&["LeftHand"]),
                ],
                vec![("head", list(&["HeadTop_End"]))],
            ),
            _ => return None,
        };
        Some(JointMap {
            name: name.to_string(),
            joints,
            tips: tips.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        })
    }

    /// Parses a user map (JSON, see the module documentation).
    pub fn from_json(bytes: &[u8]) -> Result<JointMap, DataError> {
        let jerr = |m: String| DataError::format(FileKind::Json, None, m);
        let v: Value = serde_json::from_slice(bytes)
            .map_err(|e| DataError::format(FileKind::Json, Some(e.line()), e.to_string()))?;
        let obj = v.as_object().ok_or_else(|| jerr("a joint map must be a JSON object".into()))?;
        for k in obj.keys() {
            if !["name", "joints", "tips"].contains(&k.as_str()) {
                return Err(jerr(format!("unknown field '{k}' (expected name, joints, tips)")));
            }
        }
        let name = match obj.get("name") {
            None => "custom".to_string(),
            Some(Value::String(s)) => s.clone(),
            Some(_) => return Err(jerr("field 'name' must be a string".into())),
        };
        let names = |field: &str, v: &Value| -> Result<Vec<String>, DataError> {
            match v {
                Value::String(s) if !s.is_empty() => Ok(vec![s.clone()]),
                Value::Array(a) if !a.is_empty() => a
                    .iter()
                    .map(|x| match x {
                        Value::String(s) if !s.is_empty() => Ok(s.clone()),
                        _ => Err(jerr(format!("'{field}' must list non-empty joint names"))),
                    })
                    .collect(),
                _ => Err(jerr(format!("'{field}' must be a joint name or a list of names"))),
            }
        };
        let joints_obj =
            obj.get("joints").and_then(Value::as_object).ok_or_else(|| jerr("missing object field 'joints'".into()))?;
        for k in joints_obj.keys() {
            if !MODEL_JOINTS.contains(&k.as_str()) {
                return Err(jerr(format!(
                    "'joints.{k}' is not a model joint (expected one of {})",
                    MODEL_JOINTS.join(", ")
                )));
            }
        }
        let mut joints = Vec::with_capacity(12);
        for j in MODEL_JOINTS {
            let v = joints_obj.get(j).ok_or_else(|| jerr(format!("'joints' has no entry for model joint '{j}'")))?;
            joints.push(names(&format!("joints.{j}"), v)?);
        }
        let mut tips = BTreeMap::new();
        if let Some(t) = obj.get("tips") {
            let t = t.as_object().ok_or_else(|| jerr("'tips' must be an object".into()))?;
            for (k, v) in t {
                if !TIP_JOINTS.contains(&k.as_str()) {
                    return Err(jerr(format!("'tips.{k}': only head, r_wrist, l_wrist take a tip joint")));
                }
                tips.insert(k.clone(), names(&format!("tips.{k}"), v)?);
            }
        }
        Ok(JointMap { name, joints, tips })
    }

    /// Reads a user map file.
    pub fn read(path: &Path) -> Result<JointMap, DataError> {
        let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
        JointMap::from_json(&bytes).map_err(|e| e.at(path))
    }
}

/// Which map to use for a BVH file.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum MapChoice {
    /// The first built-in map that resolves every model joint.
    #[default]
    Auto,
    /// A built-in map by name.
    Named(String),
    /// A user map.
    Custom(JointMap),
}

/// A map resolved against one BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedMap {
    /// The name of the map used.
    pub map_name: String,
    /// The source joint of each model joint.
    pub source: Vec<usize>,
    /// The source joints whose rotations compose into each model joint,
    /// top-down; the last one is the mapped joint itself.
    pub paths: Vec<Vec<usize>>,
    /// The source joint names of the model joints.
    pub source_names: Vec<String>,
    /// The model skeleton (cm).
    pub skeleton: Skeleton,
}

fn base_name(name: &str) -> &str {
    name.rsplit(':').next().unwrap_or(name)
}

/// Finds the source joint for a candidate list; errors on ambiguity.
fn find_joint(bvh: &Bvh, candidates: &[String]) -> Result<Option<usize>, String> {
    for c in candidates {
        let exact: Vec<usize> = (0..bvh.joints.len()).filter(|&i| bvh.joints[i].name == *c).collect();
        if exact.len() == 1 {
            return Ok(Some(exact[0]));
        }
        let hits: Vec<usize> = (0..bvh.joints.len()).filter(|&i| base_name(&bvh.joints[i].name) == c).collect();
        match hits.len() {
            0 => continue,
            1 => return Ok(Some(hits[0])),
            _ => {
                return Err(format!(
                    "'{c}' matches several joints ({})",
                    hits.iter().map(|&i| bvh.joints[i].name.as_str()).collect::<Vec<_>>().join(", ")
                ));
            }
        }
    }
    Ok(None)
}

/// The chain from `ancestor` (exclusive; `None` = from the root inclusive)
/// down to `joint` (inclusive), or `None` if `ancestor` is not above `joint`.
fn path_between(bvh: &Bvh, ancestor: Option<usize>, joint: usize) -> Option<Vec<usize>> {
    let mut path = vec![joint];
    let mut cur = joint;
    let mut guard = 0;
    loop {
        let p = bvh.joints[cur].parent;
        if p == ancestor && ancestor.is_some() {
            break;
        }
        match p {
            Some(p) if p < cur => {
                path.push(p);
                cur = p;
            }
            _ => {
                if ancestor.is_none() {
                    break;
                }
                return None;
            }
        }
        guard += 1;
        if guard > bvh.joints.len() {
            return None;
        }
    }
    path.reverse();
    Some(path)
}

fn resolve_with(bvh: &Bvh, map: &JointMap, cm_per_unit: f64) -> Result<ResolvedMap, String> {
    if map.joints.len() != 12 {
        return Err(format!("map lists {} joints, expected 12", map.joints.len()));
    }
    let mut source = Vec::with_capacity(12);
    for (j, cands) in map.joints.iter().enumerate() {
        match find_joint(bvh, cands)? {
            Some(i) => source.push(i),
            None => {
                return Err(format!("no joint for model joint '{}' (tried {})", MODEL_JOINTS[j], cands.join(", ")));
            }
        }
    }
    for a in 0..12 {
        for b in a + 1..12 {
            if source[a] == source[b] {
                return Err(format!(
                    "model joints '{}' and '{}' both map to '{}'",
                    MODEL_JOINTS[a], MODEL_JOINTS[b], bvh.joints[source[a]].name
                ));
            }
        }
    }
    let mut paths = Vec::with_capacity(12);
    for j in 0..12 {
        let anc = MODEL_PARENTS[j].map(|p| source[p]);
        let path = path_between(bvh, anc, source[j]).ok_or_else(|| {
            format!(
                "'{}' (model {}) is not below '{}' (model {})",
                bvh.joints[source[j]].name,
                MODEL_JOINTS[j],
                anc.map(|a| bvh.joints[a].name.as_str()).unwrap_or("?"),
                MODEL_PARENTS[j].map(|p| MODEL_JOINTS[p]).unwrap_or("?")
            )
        })?;
        paths.push(path);
    }
    let scale = |v: [f64; 3]| [v[0] * cm_per_unit, v[1] * cm_per_unit, v[2] * cm_per_unit];
    let mut offsets = vec![[0.0; 3]; 12];
    for j in 1..12 {
        let mut o = [0.0; 3];
        for &k in &paths[j] {
            o = add3(o, bvh.joints[k].offset);
        }
        offsets[j] = scale(o);
    }
    let children = bvh.children();
    let mut tips = vec![[0.0; 3]; 12];
    for j in 0..12 {
        if let Some(c) = MODEL_TIP_CHILD[j] {
            tips[j] = offsets[c];
            continue;
        }
        let src = source[j];
        let name = MODEL_JOINTS[j];
        let named = match map.tips.get(name) {
            Some(c) => find_joint(bvh, c)?,
            None => None,
        };
        let tip = if let Some(t) = named {
            let path = path_between(bvh, Some(src), t)
                .ok_or_else(|| format!("tip joint '{}' is not below '{}'", bvh.joints[t].name, bvh.joints[src].name))?;
            path.iter().fold([0.0; 3], |acc, &k| add3(acc, bvh.joints[k].offset))
        } else if let Some(e) = bvh.joints[src].end_site {
            e
        } else if !children[src].is_empty() {
            let n = children[src].len() as f64;
            let sum = children[src].iter().fold([0.0; 3], |acc, &c| add3(acc, bvh.joints[c].offset));
            [sum[0] / n, sum[1] / n, sum[2] / n]
        } else {
            return Err(format!(
                "'{}' (model {name}) has no End Site or child to place its tip; name a tip joint in the map",
                bvh.joints[src].name
            ));
        };
        tips[j] = scale(tip);
    }
    let skeleton = Skeleton {
        joints: MODEL_JOINTS.iter().map(|s| s.to_string()).collect(),
        parents: MODEL_PARENTS.to_vec(),
        offsets,
        tips,
    };
    skeleton.validate().map_err(|e| e.to_string())?;
    Ok(ResolvedMap {
        map_name: map.name.clone(),
        source_names: source.iter().map(|&i| bvh.joints[i].name.clone()).collect(),
        source,
        paths,
        skeleton,
    })
}

/// Resolves a map against `bvh`; `cm_per_unit` converts the file's length
/// unit to centimetres (1 for files in cm, 100 for metres, 2.54 for inches).
pub fn resolve(bvh: &Bvh, choice: &MapChoice, cm_per_unit: f64) -> Result<ResolvedMap, DataError> {
    if !(cm_per_unit.is_finite() && cm_per_unit > 0.0) {
        return Err(DataError::config(format!("cm_per_unit {cm_per_unit} must be a positive number")));
    }
    let fail = |m: String| DataError::Invalid { path: None, message: format!("joint map: {m}") };
    match choice {
        MapChoice::Custom(map) => resolve_with(bvh, map, cm_per_unit).map_err(|m| fail(format!("{}: {m}", map.name))),
        MapChoice::Named(n) => {
            let map = JointMap::builtin(n).ok_or_else(|| {
                DataError::config(format!("unknown joint map '{n}' (built-in maps: {})", JointMap::BUILTIN.join(", ")))
            })?;
            resolve_with(bvh, &map, cm_per_unit).map_err(|m| fail(format!("{n}: {m}")))
        }
        MapChoice::Auto => {
            let mut problems = Vec::new();
            for n in JointMap::BUILTIN {
                let Some(map) = JointMap::builtin(n) else { continue };
                match resolve_with(bvh, &map, cm_per_unit) {
                    Ok(r) => return Ok(r),
                    Err(m) => problems.push(format!("{n}: {m}")),
                }
            }
            Err(fail(format!("no built-in map fits this skeleton ({}); pass a joint map file", problems.join("; "))))
        }
    }
}

impl ResolvedMap {
    /// Checks this map was resolved against `bvh`'s hierarchy.
    pub fn check_fits(&self, bvh: &Bvh) -> Result<(), DataError> {
        let n = bvh.joints.len();
        let names_match = self.source.len() == 12
            && self.paths.len() == 12
            && self.source_names.len() == 12
            && self
                .source
                .iter()
                .zip(&self.source_names)
                .all(|(&i, name)| bvh.joints.get(i).is_some_and(|j| &j.name == name));
        if !names_match || self.paths.iter().flatten().any(|&k| k >= n) {
            return Err(DataError::invalid("joint map was resolved against a different skeleton".to_string()));
        }
        Ok(())
    }

    /// The model poses `[frames, 48]` of `bvh` (at the file's frame rate),
    /// with rotations of skipped joints composed in, sign-continuous along
    /// time.
    pub fn model_poses(&self, bvh: &Bvh) -> Result<Vec<f32>, DataError> {
        bvh.validate()?;
        self.check_fits(bvh)?;
        let starts = bvh.channel_starts();
        let c = bvh.channel_count();
        let mut out = Vec::with_capacity(bvh.frames * 48);
        let mut axes = Vec::with_capacity(6);
        let mut angles = Vec::with_capacity(6);
        for t in 0..bvh.frames {
            let row = &bvh.motion[t * c..(t + 1) * c];
            for path in &self.paths {
                let mut q = Quat::IDENTITY;
                for &k in path {
                    let joint = &bvh.joints[k];
                    axes.clear();
                    angles.clear();
                    for (i, ch) in joint.channels.iter().enumerate() {
                        if let Some(a) = ch.rotation_axis() {
                            axes.push(a);
                            angles.push((row[starts[k] + i] as f64).to_radians());
                        }
                    }
                    q = q * from_euler(&axes, &angles);
                }
                let q = q.normalized().unwrap_or(Quat::IDENTITY);
                out.extend_from_slice(&q.to_f32());
            }
        }
        make_continuous(&mut out, 12);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{BvhJoint, Channel};
    use crate::fk::positions;
    use crate::quat::{Axis, norm3, sub3};

    /// (name, parent name, offset, end site) of a test joint.
    pub(crate) type Spec<'a> = (&'a str, Option<&'a str>, [f64; 3], Option<[f64; 3]>);

    /// Builds a BVH hierarchy from joint specs.
    pub(crate) fn hierarchy(spec: &[Spec<'_>], order: [Axis; 3]) -> Bvh {
        let mut joints: Vec<BvhJoint> = Vec::new();
        for (name, parent, offset, end) in spec {
            let parent = parent.map(|p| joints.iter().position(|j| j.name == p).unwrap());
            let mut channels = Vec::new();
            if parent.is_none() {
                channels.extend([Channel::Xposition, Channel::Yposition, Channel::Zposition]);
            }
            channels.extend(Channel::rotations(order));
            joints.push(BvhJoint { name: name.to_string(), parent, offset: *offset, channels, end_site: *end });
        }
        let c = joints.iter().map(|j| j.channels.len()).sum();
        Bvh { joints, frame_time: 1.0 / 30.0, frames: 1, motion: vec![0.0; c] }
    }

    /// A Mixamo-like skeleton: Hips, Spine, Spine1, Spine2, Neck, Head,
    /// HeadTop_End, both arms with a twist joint, fingers on the hands.
    fn mixamo() -> Bvh {
        let p = |s: &str| format!("mixamorig:{s}");
        type Owned = (String, Option<String>, [f64; 3], Option<[f64; 3]>);
        let names: Vec<Owned> = vec![
            (p("Hips"), None, [0.0, 100.0, 0.0], None),
            (p("Spine"), Some(p("Hips")), [0.0, 10.0, 0.0], None),
            (p("Spine1"), Some(p("Spine")), [0.0, 10.0, 0.0], None),
            (p("Spine2"), Some(p("Spine1")), [0.0, 10.0, 0.0], None),
            (p("Neck"), Some(p("Spine2")), [0.0, 15.0, 0.0], None),
            (p("Head"), Some(p("Neck")), [0.0, 10.0, 0.0], None),
            (p("HeadTop_End"), Some(p("Head")), [0.0, 18.0, 4.0], Some([0.0, 1.0, 0.0])),
            (p("RightShoulder"), Some(p("Spine2")), [-5.0, 12.0, 0.0], None),
            (p("RightArm"), Some(p("RightShoulder")), [-12.0, 0.0, 0.0], None),
            (p("RightForeArm"), Some(p("RightArm")), [-28.0, 0.0, 0.0], None),
            (p("RightHand"), Some(p("RightForeArm")), [-25.0, 0.0, 0.0], None),
            (p("RightHandIndex1"), Some(p("RightHand")), [-9.0, 0.0, 2.0], Some([-3.0, 0.0, 0.0])),
            (p("RightHandPinky1"), Some(p("RightHand")), [-7.0, 0.0, -2.0], Some([-3.0, 0.0, 0.0])),
            (p("LeftShoulder"), Some(p("Spine2")), [5.0, 12.0, 0.0], None),
            (p("LeftArm"), Some(p("LeftShoulder")), [12.0, 0.0, 0.0], None),
            (p("LeftForeArm"), Some(p("LeftArm")), [28.0, 0.0, 0.0], None),
            (p("LeftHand"), Some(p("LeftForeArm")), [25.0, 0.0, 0.0], Some([10.0, 0.0, 0.0])),
            (p("LeftUpLeg"), Some(p("Hips")), [9.0, -5.0, 0.0], Some([0.0, -40.0, 0.0])),
        ];
        let spec: Vec<Spec<'_>> = names.iter().map(|(n, p, o, e)| (n.as_str(), p.as_deref(), *o, *e)).collect();
        hierarchy(&spec, [Axis::Z, Axis::X, Axis::Y])
    }

    #[test]
    fn auto_detects_mixamo_with_namespaces() {
        let b = mixamo();
        let r = resolve(&b, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(r.map_name, "mixamo");
        assert_eq!(r.source_names[1], "mixamorig:Spine2");
        // spine composes Hips and Spine; chest composes Spine1 and Spine2.
        assert_eq!(r.paths[0], vec![0, 1]);
        assert_eq!(r.paths[1], vec![2, 3]);
        assert_eq!(r.skeleton.offsets[0], [0.0; 3]);
        assert_eq!(r.skeleton.offsets[1], [0.0, 20.0, 0.0]);
        // head tip from the map's HeadTop_End; r_wrist tip = mean of fingers.
        assert_eq!(r.skeleton.tips[3], [0.0, 18.0, 4.0]);
        assert_eq!(r.skeleton.tips[7], [-8.0, 0.0, 0.0]);
        // l_wrist has an End Site: it wins over the mean of children.
        assert_eq!(r.skeleton.tips[11], [10.0, 0.0, 0.0]);
        let r = resolve(&b, &MapChoice::Auto, 2.54).unwrap();
        assert!((r.skeleton.offsets[6][0] + 28.0 * 2.54).abs() < 1e-9);
    }

    #[test]
    fn composition_preserves_global_rotations_and_positions() {
        let mut b = mixamo();
        let c = b.channel_count();
        let starts = b.channel_starts();
        // Rotate every joint by something different.
        for (k, j) in b.joints.iter().enumerate() {
            let s = starts[k] + if j.parent.is_none() { 3 } else { 0 };
            for a in 0..3 {
                b.motion[s + a] = ((k * 7 + a * 3) % 11) as f32 * 4.0 - 20.0;
            }
        }
        assert_eq!(b.motion.len(), c);
        let r = resolve(&b, &MapChoice::Named("mixamo".into()), 1.0).unwrap();
        let poses = r.model_poses(&b).unwrap();
        let (g, o) = b.global_pose(0).unwrap();
        // Model FK global rotations equal the source globals of the mapped joints.
        let mut fk = crate::fk::Fk::new(&r.skeleton).unwrap();
        let mut pts = vec![[0.0; 3]; 12];
        fk.frame(&poses, 0, &mut pts).unwrap();
        for j in 0..12 {
            let gs = g[r.source[j]];
            assert!(fk.globals()[j].angle_to(gs) < 1e-5, "joint {j}");
        }
        // Joint origins agree where no skipped joint moves a bone: the arms
        // (collar and below hang straight off Spine2).
        let spine_origin = o[r.source[0]];
        for j in [5, 6, 7, 9, 10, 11] {
            let src = sub3(o[r.source[j]], spine_origin);
            let model = fk.origins()[j];
            // Spine1 lies between spine and chest with a 10 cm offset, so the
            // model chest origin differs; compare arm geometry relative to chest.
            let src_rel = sub3(src, sub3(o[r.source[1]], spine_origin));
            let model_rel = sub3(model, fk.origins()[1]);
            assert!(norm3(sub3(src_rel, model_rel)) < 1e-3, "joint {j}: {src_rel:?} vs {model_rel:?}");
        }
    }

    #[test]
    fn intermediates_at_zero_offset_compose_exactly() {
        // A twist joint co-located with the elbow: FK positions agree exactly.
        let spec = [
            ("hips", None, [0.0, 90.0, 0.0], None),
            ("spine", Some("hips"), [0.0, 8.0, 0.0], None),
            ("chest", Some("spine"), [0.0, 18.0, 0.0], None),
            ("neck", Some("chest"), [0.0, 24.0, 0.0], None),
            ("head", Some("neck"), [0.0, 10.0, 0.0], Some([0.0, 18.0, 5.0])),
            ("r_collar", Some("chest"), [-3.0, 20.0, 0.0], None),
            ("r_shoulder", Some("r_collar"), [-15.0, 0.0, 0.0], None),
            ("r_twist", Some("r_shoulder"), [-28.0, 0.0, 0.0], None),
            ("r_elbow", Some("r_twist"), [0.0, 0.0, 0.0], None),
            ("r_wrist", Some("r_elbow"), [-25.0, 0.0, 0.0], Some([-10.0, 0.0, 2.0])),
            ("l_collar", Some("chest"), [3.0, 20.0, 0.0], None),
            ("l_shoulder", Some("l_collar"), [15.0, 0.0, 0.0], None),
            ("l_elbow", Some("l_shoulder"), [28.0, 0.0, 0.0], None),
            ("l_wrist", Some("l_elbow"), [25.0, 0.0, 0.0], Some([10.0, 0.0, 2.0])),
        ];
        let mut b = hierarchy(&spec, [Axis::Y, Axis::X, Axis::Z]);
        for (i, v) in b.motion.iter_mut().enumerate().skip(3) {
            *v = ((i * 13) % 17) as f32 * 3.0 - 25.0;
        }
        let r = resolve(&b, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(r.map_name, "dram");
        assert_eq!(r.paths[6], vec![7, 8]);
        let poses = r.model_poses(&b).unwrap();
        let pts = positions(&r.skeleton, &poses).unwrap();
        let (g, o) = b.global_pose(0).unwrap();
        let origin = o[1];
        // r_elbow's point is the wrist's origin; r_wrist's is its end site.
        let wrist = sub3(o[9], origin);
        assert!(norm3(sub3(pts[6], wrist)) < 1e-3);
        let hand = sub3(add3(o[9], g[9].rotate([-10.0, 0.0, 2.0])), origin);
        assert!(norm3(sub3(pts[7], hand)) < 1e-3);
    }

    #[test]
    fn missing_and_misplaced_joints_are_reported() {
        let mut b = mixamo();
        b.joints[10].name = "mixamorig:RightPaw".into();
        let e = resolve(&b, &MapChoice::Named("mixamo".into()), 1.0).unwrap_err().to_string();
        assert!(e.contains("r_wrist") && e.contains("RightHand"), "{e}");
        let e = resolve(&b, &MapChoice::Auto, 1.0).unwrap_err().to_string();
        assert!(e.contains("no built-in map fits"), "{e}");
        assert!(resolve(&mixamo(), &MapChoice::Named("nope".into()), 1.0).is_err());
        assert!(resolve(&mixamo(), &MapChoice::Auto, 0.0).is_err());
        // A user map whose chest is not below its spine.
        let mut m = JointMap::builtin("mixamo").unwrap();
        m.joints[1] = vec!["LeftUpLeg".into()];
        let e = resolve(&mixamo(), &MapChoice::Custom(m), 1.0).unwrap_err().to_string();
        assert!(e.contains("is not below"), "{e}");
    }

    #[test]
    fn user_map_json() {
        let text = r#"{"name": "rig", "joints": {
            "spine": "Spine", "chest": ["Spine9", "Spine2"], "neck": "Neck", "head": "Head",
            "r_collar": "RightShoulder", "r_shoulder": "RightArm", "r_elbow": "RightForeArm", "r_wrist": "RightHand",
            "l_collar": "LeftShoulder", "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm", "l_wrist": "LeftHand"},
            "tips": {"r_wrist": "RightHandIndex1"}}"#;
        let m = JointMap::from_json(text.as_bytes()).unwrap();
        assert_eq!(m.name, "rig");
        let r = resolve(&mixamo(), &MapChoice::Custom(m), 1.0).unwrap();
        assert_eq!(r.source_names[1], "mixamorig:Spine2");
        assert_eq!(r.skeleton.tips[7], [-9.0, 0.0, 2.0]);
        let bad = text.replace("\"neck\": \"Neck\",", "");
        let e = JointMap::from_json(bad.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("'neck'"), "{e}");
        let bad = text.replace("\"tips\"", "\"tipz\"");
        assert!(JointMap::from_json(bad.as_bytes()).unwrap_err().to_string().contains("tipz"));
        let bad = text.replace("\"spine\": \"Spine\"", "\"spline\": \"Spine\"");
        assert!(JointMap::from_json(bad.as_bytes()).unwrap_err().to_string().contains("spline"));
        assert!(JointMap::from_json(b"[1,2]").is_err());
        assert!(JointMap::from_json(b"{not json").is_err());
    }

    #[test]
    fn genea_and_cmu_names() {
        let genea = [
            ("body_world", None, [0.0, 0.0, 0.0], None),
            ("b_root", Some("body_world"), [0.0, 95.0, 0.0], None),
            ("b_spine0", Some("b_root"), [0.0, 5.0, 0.0], None),
            ("b_spine1", Some("b_spine0"), [0.0, 8.0, 0.0], None),
            ("b_spine2", Some("b_spine1"), [0.0, 8.0, 0.0], None),
            ("b_spine3", Some("b_spine2"), [0.0, 8.0, 0.0], None),
            ("b_neck0", Some("b_spine3"), [0.0, 20.0, 0.0], None),
            ("b_head", Some("b_neck0"), [0.0, 10.0, 0.0], None),
            ("b_head_null", Some("b_head"), [0.0, 17.0, 3.0], Some([0.0, 1.0, 0.0])),
            ("b_r_shoulder", Some("b_spine3"), [-3.0, 16.0, 0.0], None),
            ("p_r_scap", Some("b_r_shoulder"), [-6.0, 0.0, -3.0], Some([0.0, -1.0, 0.0])),
            ("b_r_arm", Some("b_r_shoulder"), [-14.0, 0.0, 0.0], None),
            ("b_r_arm_twist", Some("b_r_arm"), [-14.0, 0.0, 0.0], None),
            ("b_r_forearm", Some("b_r_arm_twist"), [-14.0, 0.0, 0.0], None),
            ("b_r_wrist_twist", Some("b_r_forearm"), [-12.0, 0.0, 0.0], None),
            ("b_r_wrist", Some("b_r_wrist_twist"), [-12.0, 0.0, 0.0], Some([-9.0, 0.0, 0.0])),
            ("b_l_shoulder", Some("b_spine3"), [3.0, 16.0, 0.0], None),
            ("b_l_arm", Some("b_l_shoulder"), [14.0, 0.0, 0.0], None),
            ("b_l_forearm", Some("b_l_arm"), [28.0, 0.0, 0.0], None),
            ("b_l_wrist", Some("b_l_forearm"), [24.0, 0.0, 0.0], Some([9.0, 0.0, 0.0])),
        ];
        let b = hierarchy(&genea, [Axis::X, Axis::Y, Axis::Z]);
        let r = resolve(&b, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(r.map_name, "genea");
        assert_eq!(r.paths[0], vec![0, 1, 2]);
        assert_eq!(r.paths[6], vec![12, 13]);
        assert_eq!(r.skeleton.offsets[6], [-28.0, 0.0, 0.0]);
        assert_eq!(r.skeleton.tips[3], [0.0, 17.0, 3.0]);
        let cmu = [
            ("hip", None, [0.0, 0.0, 0.0], None),
            ("abdomen", Some("hip"), [0.0, 8.0, 0.0], None),
            ("chest", Some("abdomen"), [0.0, 15.0, 0.0], None),
            ("neck", Some("chest"), [0.0, 20.0, 0.0], None),
            ("head", Some("neck"), [0.0, 8.0, 0.0], Some([0.0, 15.0, 0.0])),
            ("rCollar", Some("chest"), [-3.0, 18.0, 0.0], None),
            ("rShldr", Some("rCollar"), [-12.0, 0.0, 0.0], None),
            ("rForeArm", Some("rShldr"), [-26.0, 0.0, 0.0], None),
            ("rHand", Some("rForeArm"), [-24.0, 0.0, 0.0], Some([-8.0, 0.0, 0.0])),
            ("lCollar", Some("chest"), [3.0, 18.0, 0.0], None),
            ("lShldr", Some("lCollar"), [12.0, 0.0, 0.0], None),
            ("lForeArm", Some("lShldr"), [26.0, 0.0, 0.0], None),
            ("lHand", Some("lForeArm"), [24.0, 0.0, 0.0], Some([8.0, 0.0, 0.0])),
        ];
        let b = hierarchy(&cmu, [Axis::Z, Axis::Y, Axis::X]);
        let r = resolve(&b, &MapChoice::Auto, 1.0).unwrap();
        assert_eq!(r.map_name, "cmu");
        assert_eq!(r.source_names[1], "chest");
    }

    #[test]
    fn a_map_only_fits_its_own_skeleton() {
        let m = mixamo();
        let r = resolve(&m, &MapChoice::Auto, 1.0).unwrap();
        let mut other = mixamo();
        other.joints[10].name = "mixamorig:Paw".into();
        let e = r.model_poses(&other).unwrap_err().to_string();
        assert!(e.contains("different skeleton"), "{e}");
        other.joints.truncate(3);
        assert!(r.check_fits(&other).is_err());
    }

    #[test]
    fn ambiguous_names_are_errors() {
        let mut b = mixamo();
        b.joints[17].name = "other:RightHand".into();
        let e = resolve(&b, &MapChoice::Named("mixamo".into()), 1.0).unwrap_err().to_string();
        assert!(e.contains("matches several joints"), "{e}");
    }
}
