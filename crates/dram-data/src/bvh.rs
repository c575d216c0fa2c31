//! Our own strict BVH reader and writer.
//!
//! Reading accepts any nesting depth (parsed without recursion), `End Site`
//! blocks, per-joint channel lists in any order (each joint's own order is
//! honoured), CRLF or LF line ends, tabs or spaces, and a UTF-8 byte-order
//! mark. Keywords (`HIERARCHY`, `ROOT`, `JOINT`, `End Site`, `OFFSET`,
//! `CHANNELS`, `MOTION`, `Frames:`, `Frame Time:`) are read in any letter
//! case, as exporters write them (`Frame time:`, `End site`, `FRAMES:`); a
//! `MOTION` not in capitals ends the hierarchy only as the first word of its
//! line, so that a joint name may hold the word. Rotations are in degrees.
//! Errors name the line. Strict rules: every
//! `ROOT`/`JOINT` has one `OFFSET` and one `CHANNELS` line; channel names are
//! the six BVH names (any letter case), none repeated within a joint; joint
//! names are unique; `Frames:` equals the number of frame lines and each frame
//! line has exactly as many finite numbers as there are channels. Joint names
//! may contain spaces (the rest of the line is the name).
//!
//! Translation channels of non-root joints are kept in the motion but ignored
//! by our kinematics (bones are rigid; root translation is not modelled).

use std::collections::HashSet;
use std::io::Write;
use std::path::Path;

use crate::error::{DataError, FileKind};
use crate::quat::{Axis, Quat, add3, from_euler};

/// One BVH channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Translation along x.
    Xposition,
    /// Translation along y.
    Yposition,
    /// Translation along z.
    Zposition,
    /// Rotation about x, degrees.
    Xrotation,
    /// Rotation about y, degrees.
    Yrotation,
    /// Rotation about z, degrees.
    Zrotation,
}

impl Channel {
    /// Parses a channel name, any letter case.
    pub fn parse(s: &str) -> Option<Channel> {
        Some(match s.to_ascii_lowercase().as_str() {
            "xposition" => Channel::Xposition,
            "yposition" => Channel::Yposition,
            "zposition" => Channel::Zposition,
            "xrotation" => Channel::Xrotation,
            "yrotation" => Channel::Yrotation,
            "zrotation" => Channel::Zrotation,
            _ => return None,
        })
    }

    /// The canonical name (`Xposition`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Channel::Xposition => "Xposition",
            Channel::Yposition => "Yposition",
            Channel::Zposition => "Zposition",
            Channel::Xrotation => "Xrotation",
            Channel::Yrotation => "Yrotation",
            Channel::Zrotation => "Zrotation",
        }
    }

    /// The rotation axis of a rotation channel.
    pub fn rotation_axis(self) -> Option<Axis> {
        match self {
            Channel::Xrotation => Some(Axis::X),
            Channel::Yrotation => Some(Axis::Y),
            Channel::Zrotation => Some(Axis::Z),
            _ => None,
        }
    }

    /// The axis of a translation channel.
    pub fn position_axis(self) -> Option<Axis> {
        match self {
            Channel::Xposition => Some(Axis::X),
            Channel::Yposition => Some(Axis::Y),
            Channel::Zposition => Some(Axis::Z),
            _ => None,
        }
    }

    /// The three rotation channels in the order of `order`.
    pub fn rotations(order: [Axis; 3]) -> [Channel; 3] {
        order.map(|a| match a {
            Axis::X => Channel::Xrotation,
            Axis::Y => Channel::Yrotation,
            Axis::Z => Channel::Zrotation,
        })
    }
}

/// One joint of a BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct BvhJoint {
    /// The joint's name.
    pub name: String,
    /// Index of the parent joint (`None` for the root).
    pub parent: Option<usize>,
    /// Offset from the parent's origin in the parent's rest frame.
    pub offset: [f64; 3],
    /// The joint's channels in file order.
    pub channels: Vec<Channel>,
    /// The offset of the `End Site`, if the joint has one.
    pub end_site: Option<[f64; 3]>,
}

impl BvhJoint {
    /// The joint's rotation axes in channel order.
    pub fn rotation_order(&self) -> Vec<Axis> {
        self.channels.iter().filter_map(|c| c.rotation_axis()).collect()
    }
}

/// A parsed BVH file: the hierarchy in file order (depth-first, parents before
/// children; index 0 is the root) and the motion as `frames x channels`
/// values in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    /// Joints in file order.
    pub joints: Vec<BvhJoint>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Number of frames.
    pub frames: usize,
    /// `frames * channel_count()` values, frame-major.
    pub motion: Vec<f32>,
}

impl Bvh {
    /// Total channels per frame.
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Index of each joint's first channel in a frame row.
    pub fn channel_starts(&self) -> Vec<usize> {
        let mut starts = Vec::with_capacity(self.joints.len());
        let mut at = 0;
        for j in &self.joints {
            starts.push(at);
            at += j.channels.len();
        }
        starts
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }

    /// Duration covered by the frames, `frames * frame_time` seconds.
    pub fn duration(&self) -> f64 {
        self.frames as f64 * self.frame_time
    }

    /// Index of a joint by exact name.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Direct children of each joint.
    pub fn children(&self) -> Vec<Vec<usize>> {
        let mut ch = vec![Vec::new(); self.joints.len()];
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent
                && p < i
            {
                ch[p].push(i);
            }
        }
        ch
    }

    /// One frame's values (`None` past the motion).
    pub fn frame(&self, t: usize) -> Option<&[f32]> {
        let c = self.channel_count();
        self.motion.get(t.checked_mul(c)?..t.checked_add(1)?.checked_mul(c)?)
    }

    /// The local rotation of every joint at frame `t` (identity for joints
    /// without rotation channels); `None` past the motion.
    pub fn local_rotations(&self, t: usize) -> Option<Vec<Quat>> {
        let row = self.frame(t)?;
        let mut out = Vec::with_capacity(self.joints.len());
        let mut at = 0;
        let mut axes = Vec::with_capacity(3);
        let mut angles = Vec::with_capacity(3);
        for j in &self.joints {
            axes.clear();
            angles.clear();
            for (k, ch) in j.channels.iter().enumerate() {
                if let Some(a) = ch.rotation_axis() {
                    axes.push(a);
                    angles.push((row[at + k] as f64).to_radians());
                }
            }
            at += j.channels.len();
            out.push(from_euler(&axes, &angles));
        }
        Some(out)
    }

    /// Global rotations and origins of every joint at frame `t` on the full
    /// skeleton, with the root fixed at its offset (translations ignored);
    /// `None` past the motion.
    pub fn global_pose(&self, t: usize) -> Option<(Vec<Quat>, Vec<[f64; 3]>)> {
        let local = self.local_rotations(t)?;
        let n = self.joints.len();
        let mut g = vec![Quat::IDENTITY; n];
        let mut o = vec![[0.0; 3]; n];
        for (i, j) in self.joints.iter().enumerate() {
            match j.parent {
                Some(p) if p < i => {
                    o[i] = add3(o[p], g[p].rotate(j.offset));
                    g[i] = g[p] * local[i];
                }
                _ => {
                    o[i] = j.offset;
                    g[i] = local[i];
                }
            }
        }
        Some((g, o))
    }

    /// Checks the structure: a root first, parents before children in
    /// depth-first order, unique names, finite offsets, no repeated channel,
    /// a positive frame time and a motion of `frames * channels` finite values.
    pub fn validate(&self) -> Result<(), DataError> {
        let bad = |m: String| Err(DataError::format(FileKind::Bvh, None, m));
        if self.joints.is_empty() {
            return bad("no joints".into());
        }
        let mut stack: Vec<usize> = Vec::new();
        let mut names: HashSet<&str> = HashSet::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            match j.parent {
                None if i == 0 => {}
                None => return bad(format!("joint '{}' is a second root", j.name)),
                Some(p) => {
                    while let Some(&top) = stack.last() {
                        if top == p {
                            break;
                        }
                        stack.pop();
                    }
                    if stack.last() != Some(&p) {
                        return bad(format!("joint '{}' is not in depth-first order after its parent", j.name));
                    }
                }
            }
            stack.push(i);
            if !names.insert(j.name.as_str()) {
                return bad(format!("joint name '{}' appears twice", j.name));
            }
            if j.name.is_empty() || j.name.chars().any(|c| c == '{' || c == '}' || c.is_control()) {
                return bad(format!("joint name {:?} cannot be written", j.name));
            }
            // The reader splits a name line at spaces and tabs and joins the
            // words with one space, and stops at the word MOTION: a name
            // must read back as itself.
            let words: Vec<&str> = j.name.split([' ', '\t']).filter(|w| !w.is_empty()).collect();
            if words.join(" ") != j.name || words.contains(&"MOTION") {
                return bad(format!(
                    "joint name {:?} would not read back as written (names are words separated by single spaces, none of them MOTION)",
                    j.name
                ));
            }
            if !j.offset.iter().chain(j.end_site.iter().flatten()).all(|v| v.is_finite()) {
                return bad(format!("joint '{}' has a non-finite offset", j.name));
            }
            for (k, c) in j.channels.iter().enumerate() {
                if j.channels[..k].contains(c) {
                    return bad(format!("joint '{}' repeats channel {}", j.name, c.name()));
                }
            }
        }
        if let Some(m) = frame_time_fault(self.frame_time, &self.frame_time.to_string()) {
            return bad(m);
        }
        let c = self.channel_count();
        if c == 0 {
            return bad("no channels".into());
        }
        if self.frames.checked_mul(c) != Some(self.motion.len()) {
            return bad(format!(
                "motion holds {} values, expected {} frames x {} channels",
                self.motion.len(),
                self.frames,
                c
            ));
        }
        if let Some(k) = self.motion.iter().position(|v| !v.is_finite()) {
            return bad(format!("frame {}, channel {}: non-finite value", k / c, k % c));
        }
        Ok(())
    }
}

/// The frame times (seconds) a BVH file may declare: 0.1 to 100,000 frames
/// per second. Anything outside is a corrupt header, not a recording, and
/// resampling it to the model clock would ask for absurd lengths.
pub const FRAME_TIMES: std::ops::RangeInclusive<f64> = 1e-5..=10.0;

/// Why `frame_time` (written as `shown`) is not in [`FRAME_TIMES`], if it is
/// not.
fn frame_time_fault(frame_time: f64, shown: &str) -> Option<String> {
    (!FRAME_TIMES.contains(&frame_time)).then(|| {
        format!(
            "frame time {shown} s is outside {} to {} s (0.1 to 100,000 frames per second)",
            FRAME_TIMES.start(),
            FRAME_TIMES.end()
        )
    })
}

/// Reads and parses a BVH file; errors name the file and line.
pub fn read(path: &Path) -> Result<Bvh, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse(&bytes).map_err(|e| e.at(path))
}

struct Tok<'a> {
    text: &'a str,
    line: usize,
    /// The first word of its line.
    first: bool,
}

impl Tok<'_> {
    /// The `MOTION` keyword: in capitals anywhere (as before keywords were
    /// read in any case), in another case only as the first word of its line
    /// (a joint name never is: it follows `ROOT`/`JOINT` on their line).
    fn is_motion(&self) -> bool {
        self.text == "MOTION" || (self.first && self.text.eq_ignore_ascii_case("MOTION"))
    }
}

/// `word` with the prefix `key` in any letter case cut off, if it has it.
fn strip_prefix_any_case<'a>(word: &'a str, key: &str) -> Option<&'a str> {
    word.get(..key.len()).filter(|p| p.eq_ignore_ascii_case(key)).map(|_| &word[key.len()..])
}

fn err(line: usize, msg: impl Into<String>) -> DataError {
    DataError::format(FileKind::Bvh, Some(line), msg)
}

fn parse_number(t: &Tok<'_>, what: &str) -> Result<f64, DataError> {
    match t.text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(err(t.line, format!("{what}: '{}' is not a finite number", t.text))),
        Err(_) => Err(err(t.line, format!("{what}: expected a number, found '{}'", t.text))),
    }
}

/// Parses BVH bytes.
pub fn parse(bytes: &[u8]) -> Result<Bvh, DataError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count();
        err(line, "not UTF-8 text")
    })?;
    let lines: Vec<&str> = text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l)).collect();

    // Tokens of the hierarchy, up to and including MOTION.
    let mut toks: Vec<Tok<'_>> = Vec::new();
    let mut motion_line = None;
    'outer: for (li, line) in lines.iter().enumerate() {
        for (k, t) in line.split([' ', '\t']).filter(|s| !s.is_empty()).enumerate() {
            let tok = Tok { text: t, line: li + 1, first: k == 0 };
            let motion = tok.is_motion();
            toks.push(tok);
            if motion {
                motion_line = Some(li);
                break 'outer;
            }
        }
    }
    // The last line of the text (a final newline ends a line, it does not
    // start one).
    let last_line = if lines.len() > 1 && lines.last() == Some(&"") { lines.len() - 1 } else { lines.len() };
    let mut pos = 0usize;
    let next = |pos: &mut usize, what: &str| -> Result<usize, DataError> {
        if *pos < toks.len() {
            *pos += 1;
            Ok(*pos - 1)
        } else {
            Err(err(last_line, format!("unexpected end of file, expected {what}")))
        }
    };

    let first = next(&mut pos, "HIERARCHY")?;
    if !toks[first].text.eq_ignore_ascii_case("HIERARCHY") {
        return Err(err(toks[first].line, format!("expected HIERARCHY, found '{}'", toks[first].text)));
    }

    #[derive(PartialEq)]
    enum Block {
        Joint(usize),
        EndSite(usize),
    }
    struct Pending {
        offset: bool,
        channels: bool,
    }
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut pending: Vec<Pending> = Vec::new();
    let mut stack: Vec<Block> = Vec::new();
    let mut end_offset_seen = false;
    let mut root_done = false;
    let mut seen_names: HashSet<String> = HashSet::new();

    // Reads the name after ROOT/JOINT: the rest of the line (a trailing '{' is
    // the block's brace).
    let read_name = |pos: &mut usize, kw_line: usize| -> Result<(String, bool), DataError> {
        let mut parts: Vec<&str> = Vec::new();
        let mut brace = false;
        while *pos < toks.len() && toks[*pos].line == kw_line && !toks[*pos].is_motion() {
            let t = toks[*pos].text;
            *pos += 1;
            if t == "{" {
                brace = true;
                break;
            }
            if let Some(stripped) = t.strip_suffix('{') {
                parts.push(stripped);
                brace = true;
                break;
            }
            parts.push(t);
        }
        if parts.is_empty() {
            return Err(err(kw_line, "expected a joint name"));
        }
        let name = parts.join(" ");
        if name.chars().any(|c| c == '{' || c == '}' || c.is_control()) {
            return Err(err(kw_line, format!("joint name {name:?} contains a brace or a control character")));
        }
        Ok((name, brace))
    };
    let expect_brace = |pos: &mut usize, already: bool| -> Result<(), DataError> {
        if already {
            return Ok(());
        }
        let i = next(pos, "'{'")?;
        if toks[i].text != "{" {
            return Err(err(toks[i].line, format!("expected '{{', found '{}'", toks[i].text)));
        }
        Ok(())
    };

    loop {
        let i = next(&mut pos, "a hierarchy keyword")?;
        let t = &toks[i];
        // Keywords in any case; a `motion` that does not end the hierarchy
        // (see `Tok::is_motion`) is no keyword.
        let kw = if t.is_motion() {
            "MOTION".to_string()
        } else if t.text.eq_ignore_ascii_case("MOTION") {
            t.text.to_string()
        } else {
            t.text.to_ascii_uppercase()
        };
        match kw.as_str() {
            "ROOT" | "JOINT" => {
                if kw == "ROOT" && (root_done || !stack.is_empty()) {
                    return Err(err(t.line, "only one ROOT hierarchy is supported"));
                }
                if kw == "JOINT" {
                    match stack.last() {
                        Some(Block::Joint(_)) => {}
                        Some(Block::EndSite(_)) => {
                            return Err(err(t.line, "JOINT inside an End Site"));
                        }
                        None => return Err(err(t.line, "JOINT outside the ROOT block")),
                    }
                }
                let (name, brace) = read_name(&mut pos, t.line)?;
                if !seen_names.insert(name.clone()) {
                    return Err(err(t.line, format!("joint name '{name}' appears twice")));
                }
                expect_brace(&mut pos, brace)?;
                let parent = match stack.last() {
                    Some(Block::Joint(p)) => Some(*p),
                    _ => None,
                };
                joints.push(BvhJoint { name, parent, offset: [0.0; 3], channels: Vec::new(), end_site: None });
                pending.push(Pending { offset: false, channels: false });
                stack.push(Block::Joint(joints.len() - 1));
            }
            "END" => {
                let line = t.line;
                let j = match stack.last() {
                    Some(Block::Joint(j)) => *j,
                    _ => return Err(err(line, "End Site outside a joint")),
                };
                let s = next(&mut pos, "Site")?;
                if !toks[s].text.eq_ignore_ascii_case("Site") {
                    return Err(err(toks[s].line, format!("expected 'Site' after 'End', found '{}'", toks[s].text)));
                }
                if joints[j].end_site.is_some() {
                    return Err(err(line, format!("joint '{}' has a second End Site", joints[j].name)));
                }
                expect_brace(&mut pos, false)?;
                stack.push(Block::EndSite(j));
                end_offset_seen = false;
            }
            "OFFSET" => {
                let line = t.line;
                let mut v = [0.0; 3];
                for (k, slot) in v.iter_mut().enumerate() {
                    let n = next(&mut pos, "an OFFSET value")?;
                    if toks[n].line != line {
                        return Err(err(line, format!("OFFSET needs 3 numbers on its line, found {k}")));
                    }
                    *slot = parse_number(&toks[n], "OFFSET")?;
                }
                if pos < toks.len() && toks[pos].line == line {
                    return Err(err(line, "OFFSET has more than 3 numbers"));
                }
                match stack.last() {
                    Some(Block::Joint(j)) => {
                        let j = *j;
                        if pending[j].offset {
                            return Err(err(line, format!("joint '{}' has a second OFFSET", joints[j].name)));
                        }
                        pending[j].offset = true;
                        joints[j].offset = v;
                    }
                    Some(Block::EndSite(j)) => {
                        if end_offset_seen {
                            return Err(err(line, "End Site has a second OFFSET"));
                        }
                        end_offset_seen = true;
                        joints[*j].end_site = Some(v);
                    }
                    None => return Err(err(line, "OFFSET outside a joint")),
                }
            }
            "CHANNELS" => {
                let line = t.line;
                let j = match stack.last() {
                    Some(Block::Joint(j)) => *j,
                    Some(Block::EndSite(_)) => return Err(err(line, "CHANNELS inside an End Site")),
                    None => return Err(err(line, "CHANNELS outside a joint")),
                };
                if pending[j].channels {
                    return Err(err(line, format!("joint '{}' has a second CHANNELS line", joints[j].name)));
                }
                pending[j].channels = true;
                let n = next(&mut pos, "a channel count")?;
                let count: usize = toks[n]
                    .text
                    .parse()
                    .map_err(|_| err(line, format!("expected a channel count, found '{}'", toks[n].text)))?;
                if count > 6 {
                    return Err(err(line, format!("{count} channels: a joint has at most 6")));
                }
                let mut chans = Vec::with_capacity(count);
                for k in 0..count {
                    if pos >= toks.len() || toks[pos].line != line {
                        return Err(err(line, format!("CHANNELS {count} lists only {k} channel names")));
                    }
                    let name = toks[pos].text;
                    pos += 1;
                    let c = Channel::parse(name).ok_or_else(|| err(line, format!("unknown channel '{name}'")))?;
                    if chans.contains(&c) {
                        return Err(err(line, format!("channel {} listed twice", c.name())));
                    }
                    chans.push(c);
                }
                if pos < toks.len() && toks[pos].line == line {
                    return Err(err(line, format!("CHANNELS {count} lists more than {count} channel names")));
                }
                joints[j].channels = chans;
            }
            "}" => match stack.pop() {
                Some(Block::Joint(j)) => {
                    if !pending[j].offset {
                        return Err(err(t.line, format!("joint '{}' has no OFFSET", joints[j].name)));
                    }
                    if !pending[j].channels {
                        return Err(err(t.line, format!("joint '{}' has no CHANNELS", joints[j].name)));
                    }
                    if stack.is_empty() {
                        root_done = true;
                    }
                }
                Some(Block::EndSite(_)) => {
                    if !end_offset_seen {
                        return Err(err(t.line, "End Site has no OFFSET"));
                    }
                }
                None => return Err(err(t.line, "unbalanced '}'")),
            },
            "MOTION" => {
                if !stack.is_empty() {
                    return Err(err(t.line, "MOTION before the hierarchy's blocks are closed"));
                }
                if !root_done {
                    return Err(err(t.line, "MOTION before any ROOT"));
                }
                break;
            }
            _ => {
                return Err(err(t.line, format!("unexpected '{}' in the hierarchy", t.text)));
            }
        }
    }

    let motion_line = motion_line.unwrap_or(last_line);
    // "Frames: N" and "Frame Time: dt" on the next non-empty lines.
    let mut li = motion_line + 1;
    let next_line = |li: &mut usize| -> Option<(usize, Vec<&str>)> {
        while *li < lines.len() {
            let l = lines[*li];
            *li += 1;
            let parts: Vec<&str> = l.split([' ', '\t']).filter(|s| !s.is_empty()).collect();
            if !parts.is_empty() {
                return Some((*li, parts));
            }
        }
        None
    };
    let (fl, parts) = next_line(&mut li).ok_or_else(|| err(last_line, "expected 'Frames: N'"))?;
    // Keywords in any case ("FRAMES:", "Frame time:").
    let frames: usize = match parts.as_slice() {
        [k, n] if k.eq_ignore_ascii_case("Frames:") => {
            n.parse().map_err(|_| err(fl, format!("expected a frame count, found '{n}'")))?
        }
        [n] if strip_prefix_any_case(n, "Frames:").is_some() => {
            n["Frames:".len()..].parse().map_err(|_| err(fl, format!("expected a frame count, found '{n}'")))?
        }
        _ => return Err(err(fl, "expected 'Frames: N'")),
    };
    let (tl, parts) = next_line(&mut li).ok_or_else(|| err(last_line, "expected 'Frame Time: seconds'"))?;
    let ft_text = match parts.as_slice() {
        [f, k, v] if f.eq_ignore_ascii_case("Frame") && k.eq_ignore_ascii_case("Time:") => *v,
        // Written without the space, as "Frames:N" is accepted.
        [f, v]
            if f.eq_ignore_ascii_case("Frame") && strip_prefix_any_case(v, "Time:").is_some_and(|r| !r.is_empty()) =>
        {
            &v["Time:".len()..]
        }
        _ => return Err(err(tl, "expected 'Frame Time: seconds'")),
    };
    let frame_time: f64 = ft_text.parse().map_err(|_| err(tl, format!("expected a frame time, found '{ft_text}'")))?;
    if !(frame_time.is_finite() && frame_time > 0.0) {
        return Err(err(tl, format!("frame time {ft_text} is not a positive number")));
    }
    if let Some(m) = frame_time_fault(frame_time, ft_text) {
        return Err(err(tl, m));
    }

    let c: usize = joints.iter().map(|j| j.channels.len()).sum();
    if c == 0 {
        return Err(err(tl, "the hierarchy declares no channels"));
    }
    // Never reserve more than the text could hold (each value takes >= 2 bytes).
    let cap = frames.saturating_mul(c).min(text.len() / 2 + 1);
    let mut motion: Vec<f32> = Vec::with_capacity(cap);
    let mut got = 0usize;
    while li < lines.len() {
        let lno = li + 1;
        let l = lines[li];
        li += 1;
        let mut n = 0usize;
        for v in l.split([' ', '\t']).filter(|s| !s.is_empty()) {
            if n == c {
                return Err(err(lno, format!("frame line has more than {c} values")));
            }
            let x = match v.parse::<f64>() {
                Ok(x) if x.is_finite() && (x as f32).is_finite() => x,
                Ok(x) if x.is_finite() => {
                    return Err(err(lno, format!("channel {n}: '{v}' is out of range")));
                }
                Ok(_) => return Err(err(lno, format!("channel {n}: '{v}' is not a finite number"))),
                Err(_) => return Err(err(lno, format!("channel {n}: expected a number, found '{v}'"))),
            };
            motion.push(x as f32);
            n += 1;
        }
        if n == 0 {
            continue;
        }
        if n != c {
            return Err(err(lno, format!("frame line has {n} values, the hierarchy declares {c} channels")));
        }
        got += 1;
        if got > frames {
            return Err(err(lno, format!("more frame lines than 'Frames: {frames}'")));
        }
    }
    if got != frames {
        return Err(err(last_line, format!("truncated: 'Frames: {frames}' but {got} frame lines")));
    }
    Ok(Bvh { joints, frame_time, frames, motion })
}

/// Formats a value with `decimals` decimals, writing `0` for values that
/// round to zero (no `-0.000`). Values that fit are rounded through an
/// integer (fast); others use the standard formatter.
fn fmt_num(out: &mut String, v: f64, decimals: usize) {
    use std::fmt::Write as _;
    let decimals = decimals.min(15);
    let scale = 10u64.pow(decimals as u32);
    let s = v * scale as f64;
    if s.is_finite() && s.abs() < 4.0e15 {
        let r = s.round() as i64;
        if r == 0 {
            out.push('0');
            return;
        }
        if r < 0 {
            out.push('-');
        }
        let u = r.unsigned_abs();
        let _ = write!(out, "{}", u / scale);
        if decimals > 0 {
            let _ = write!(out, ".{:0width$}", u % scale, width = decimals);
        }
    } else {
        let _ = write!(out, "{v:.decimals$}");
    }
}

/// Deepest indentation the writer uses (tabs).
const MAX_INDENT: usize = 32;

/// Streams a BVH file: the hierarchy first, then one frame at a time.
pub struct BvhWriter<W: Write> {
    out: W,
    channels: usize,
    decimals: usize,
    written: usize,
    frames: usize,
    line: String,
}

impl<W: Write> BvhWriter<W> {
    /// Writes the hierarchy of `joints` (which must pass the checks of
    /// [`Bvh::validate`]) and the `MOTION` header for `frames` frames.
    pub fn new(
        mut out: W,
        joints: &[BvhJoint],
        frames: usize,
        frame_time: f64,
        decimals: usize,
    ) -> Result<Self, std::io::Error> {
        if joints.is_empty() {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "BVH without joints"));
        }
        if let Some(m) = frame_time_fault(frame_time, &frame_time.to_string()) {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("BVH {m}")));
        }
        let mut s = String::new();
        s.push_str("HIERARCHY\n");
        let mut children = vec![Vec::new(); joints.len()];
        for (i, j) in joints.iter().enumerate() {
            if let Some(p) = j.parent
                && p < i
            {
                children[p].push(i);
            }
        }
        // Iterative depth-first walk: (joint, depth, opened).
        let mut stack: Vec<(usize, usize, bool)> = vec![(0, 0, false)];
        while let Some((j, depth, opened)) = stack.pop() {
            // Indentation is capped so that deep hierarchies stay linear in size.
            let ind = "\t".repeat(depth.min(MAX_INDENT));
            if opened {
                s.push_str(&ind);
                s.push_str("}\n");
                continue;
            }
            let joint = &joints[j];
            s.push_str(&ind);
            s.push_str(if joint.parent.is_none() { "ROOT " } else { "JOINT " });
            s.push_str(&joint.name);
            s.push('\n');
            s.push_str(&ind);
            s.push_str("{\n");
            s.push_str(&ind);
            s.push_str("\tOFFSET");
            for v in joint.offset {
                s.push(' ');
                fmt_num(&mut s, v, decimals);
            }
            s.push('\n');
            s.push_str(&ind);
            s.push_str(&format!("\tCHANNELS {}", joint.channels.len()));
            for c in &joint.channels {
                s.push(' ');
                s.push_str(c.name());
            }
            s.push('\n');
            if let Some(e) = joint.end_site {
                s.push_str(&ind);
                s.push_str("\tEnd Site\n");
                s.push_str(&ind);
                s.push_str("\t{\n");
                s.push_str(&ind);
                s.push_str("\t\tOFFSET");
                for v in e {
                    s.push(' ');
                    fmt_num(&mut s, v, decimals);
                }
                s.push('\n');
                s.push_str(&ind);
                s.push_str("\t}\n");
            }
            stack.push((j, depth, true));
            for &c in children[j].iter().rev() {
                stack.push((c, depth + 1, false));
            }
        }
        s.push_str("MOTION\n");
        s.push_str(&format!("Frames: {frames}\n"));
        s.push_str(&format!("Frame Time: {frame_time}\n"));
        out.write_all(s.as_bytes())?;
        Ok(BvhWriter {
            out,
            channels: joints.iter().map(|j| j.channels.len()).sum(),
            decimals,
            written: 0,
            frames,
            line: String::new(),
        })
    }

    /// Writes one frame of `channels` values.
    pub fn frame(&mut self, values: &[f64]) -> Result<(), std::io::Error> {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("BVH frame {}, channel {k}: {} is not a finite number", self.written, values[k]),
            ));
        }
        if values.len() != self.channels || self.written >= self.frames {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "BVH frame {} of {} values, expected {} frames of {} values",
                    self.written,
                    values.len(),
                    self.frames,
                    self.channels
                ),
            ));
        }
        self.line.clear();
        for (k, &v) in values.iter().enumerate() {
            if k > 0 {
                self.line.push(' ');
            }
            fmt_num(&mut self.line, v, self.decimals);
        }
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())?;
        self.written += 1;
        Ok(())
    }

    /// Checks every announced frame was written and returns the sink.
    pub fn finish(mut self) -> Result<W, std::io::Error> {
        if self.written != self.frames {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("BVH announced {} frames, {} written", self.frames, self.written),
            ));
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

/// The BVH text of `bvh` with `decimals` decimals per value.
pub fn to_string(bvh: &Bvh, decimals: usize) -> Result<String, DataError> {
    bvh.validate()?;
    let mut buf = Vec::new();
    write_to(&mut buf, bvh, decimals).map_err(|e| DataError::invalid(e.to_string()))?;
    String::from_utf8(buf).map_err(|e| DataError::invalid(e.to_string()))
}

fn write_to<W: Write>(out: W, bvh: &Bvh, decimals: usize) -> Result<(), std::io::Error> {
    let mut w = BvhWriter::new(out, &bvh.joints, bvh.frames, bvh.frame_time, decimals)?;
    let c = bvh.channel_count();
    let mut row = vec![0.0f64; c];
    for t in 0..bvh.frames {
        for (r, v) in row.iter_mut().zip(&bvh.motion[t * c..(t + 1) * c]) {
            *r = *v as f64;
        }
        w.frame(&row)?;
    }
    w.finish()?;
    Ok(())
}

/// Writes `bvh` to `path` atomically (temporary file, then rename).
pub fn write(path: &Path, bvh: &Bvh, decimals: usize) -> Result<(), DataError> {
    bvh.validate().map_err(|e| e.at(path))?;
    crate::atomic::write_file(path, |w| write_to(w, bvh, decimals))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIMPLE: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Spine\n\t{\n\t\tOFFSET 0 10 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 5 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n0 90 0 0 0 0 10 20 30\n1 90 0 0 0 0 -10 -20 -30\n";

    #[test]
    fn parses_simple_file() {
        let b = parse(SIMPLE.as_bytes()).unwrap();
        assert_eq!(b.joints.len(), 2);
        assert_eq!(b.joints[1].name, "Spine");
        assert_eq!(b.joints[1].parent, Some(0));
        assert_eq!(b.joints[1].end_site, Some([0.0, 5.0, 0.0]));
        assert_eq!(b.channel_count(), 9);
        assert_eq!(b.frames, 2);
        assert!((b.fps() - 30.0).abs() < 1e-3);
        assert_eq!(b.frame(1).unwrap(), &[1.0, 90.0, 0.0, 0.0, 0.0, 0.0, -10.0, -20.0, -30.0]);
        assert!(b.frame(2).is_none());
        let r = b.local_rotations(0).unwrap();
        let expect =
            from_euler(&[Axis::Z, Axis::X, Axis::Y], &[10f64.to_radians(), 20f64.to_radians(), 30f64.to_radians()]);
        assert!(r[1].angle_to(expect) < 1e-6);
    }

    #[test]
    fn crlf_tabs_bom_and_names_with_spaces() {
        let text = SIMPLE.replace('\n', "\r\n").replace("JOINT Spine", "JOINT Upper Spine");
        let mut bytes = b"\xEF\xBB\xBF".to_vec();
        bytes.extend_from_slice(text.as_bytes());
        let b = parse(&bytes).unwrap();
        assert_eq!(b.joints[1].name, "Upper Spine");
        assert_eq!(b.frames, 2);
    }

    #[test]
    fn brace_on_the_name_line_and_mixed_case_channels() {
        let text = SIMPLE
            .replace("ROOT Hips\n{", "ROOT Hips {")
            .replace("Zrotation Xrotation Yrotation\n", "ZROTATION xrotation Yrotation\n");
        let b = parse(text.as_bytes()).unwrap();
        assert_eq!(b.joints[1].channels[0], Channel::Zrotation);
    }

    fn err_of(text: &str) -> DataError {
        parse(text.as_bytes()).unwrap_err()
    }

    #[test]
    fn errors_name_the_line() {
        let e = err_of(&SIMPLE.replace("OFFSET 0 10 0", "OFFSET 0 10"));
        assert_eq!(e.line(), Some(8), "{e}");
        let e = err_of(&SIMPLE.replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation"));
        assert_eq!(e.line(), Some(9));
        assert!(e.to_string().contains("unknown channel 'Wrotation'"));
        let e = err_of(&SIMPLE.replace("-10 -20 -30", "-10 -20"));
        assert_eq!(e.line(), Some(20));
        assert!(e.to_string().contains("8 values"), "{e}");
        let e = err_of(&SIMPLE.replace("-10 -20 -30", "-10 -20 -1e300"));
        assert!(e.to_string().contains("out of range"), "{e}");
        let e = err_of(&SIMPLE.replace("-10 -20 -30", "-10 nan -30"));
        assert_eq!(e.line(), Some(20));
        assert!(e.to_string().contains("not a finite number"), "{e}");
        let e = err_of(&SIMPLE.replace("Frames: 2", "Frames: 3"));
        assert!(e.to_string().contains("truncated"), "{e}");
        // The file's last line is 20: its final newline starts no line 21.
        assert_eq!(e.line(), Some(20), "{e}");
        let e = err_of(SIMPLE.replace("Frames: 2", "Frames: 3").trim_end());
        assert_eq!(e.line(), Some(20), "{e}");
        let e = err_of(&SIMPLE.replace("Frames: 2", "Frames: 1"));
        assert_eq!(e.line(), Some(20));
        let e = err_of(
            &SIMPLE.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Zrotation"),
        );
        assert!(e.to_string().contains("listed twice"));
        let e = err_of(&SIMPLE.replace("JOINT Spine", "JOINT Hips"));
        assert!(e.to_string().contains("appears twice"));
        let e = err_of(&SIMPLE.replace("Frame Time: 0.0333333", "Frame Time: 0"));
        assert_eq!(e.line(), Some(18));
        // Frame times no recording has: resampling them would ask for
        // absurd lengths (1e9 s a frame) or an infinite rate (1e-320).
        for ft in ["1e9", "1e300", "1e-320", "20"] {
            let e = err_of(&SIMPLE.replace("Frame Time: 0.0333333", &format!("Frame Time: {ft}")));
            assert_eq!(e.line(), Some(18), "{e}");
            assert!(e.to_string().contains("is outside 0.00001 to 10 s"), "{e}");
        }
        let cut = SIMPLE.find("MOTION").unwrap();
        let e = err_of(&SIMPLE[..cut]);
        assert_eq!(e.line(), Some(15), "{e}");
        let cut = SIMPLE.find("\tJOINT").unwrap();
        let e = err_of(&SIMPLE[..cut]);
        assert!(e.to_string().contains("unexpected end of file"), "{e}");
        let e = err_of(&SIMPLE.replace("\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n", ""));
        assert!(e.to_string().contains("no CHANNELS"), "{e}");
        let e = err_of(&SIMPLE.replace("JOINT Spine", "JOINT Sp{ine"));
        assert_eq!(e.line(), Some(6));
        let e = err_of(&SIMPLE.replace("HIERARCHY", "HIERARCHIE"));
        assert_eq!(e.line(), Some(1));
    }

    #[test]
    fn frame_time_without_a_space_reads_like_frames_without_one() {
        let b = parse(SIMPLE.replace("Frames: 2\nFrame Time: 0.0333333", "Frames:2\nFrame Time:0.0333333").as_bytes())
            .unwrap();
        assert_eq!((b.frames, b.frame_time), (2, 0.0333333));
        let e = err_of(&SIMPLE.replace("Frame Time: 0.0333333", "Frame Time:"));
        assert_eq!(e.line(), Some(18), "{e}");
    }

    #[test]
    fn keywords_in_any_letter_case() {
        let want = parse(SIMPLE.as_bytes()).unwrap();
        // Each form alone (every one of them was refused, naming its line).
        for (from, to) in [
            ("Frame Time:", "Frame time:"),
            ("Frame Time:", "FRAME TIME:"),
            ("Frame Time: 0.0333333", "frame time:0.0333333"),
            ("End Site", "End site"),
            ("End Site", "END SITE"),
            ("Frames:", "frames:"),
            ("Frames: 2", "FRAMES:2"),
            ("HIERARCHY", "hierarchy"),
            ("ROOT", "Root"),
            ("JOINT", "joint"),
            ("OFFSET 0 10 0", "Offset 0 10 0"),
            ("CHANNELS 6", "channels 6"),
            ("Zrotation Xrotation Yrotation\n", "ZROTATION XROTATION YROTATION\n"),
            ("MOTION", "Motion"),
            ("MOTION", "motion"),
        ] {
            let text = SIMPLE.replacen(from, to, 1);
            assert_ne!(text, SIMPLE, "{from}");
            let b = parse(text.as_bytes()).unwrap_or_else(|e| panic!("{to:?}: {e}"));
            assert_eq!(b, want, "{to:?}");
        }
        // All at once: the whole file in lower case.
        let lower = SIMPLE.to_ascii_lowercase();
        let b = parse(lower.as_bytes()).unwrap();
        assert_eq!((b.frames, b.frame_time, &b.motion), (want.frames, want.frame_time, &want.motion));
        assert_eq!(b.joints[1].name, "spine");
        assert_eq!(b.joints[1].channels, want.joints[1].channels);
        assert_eq!(b.joints[1].end_site, want.joints[1].end_site);
        // A joint name may hold the word in any case but capitals (it never
        // starts its line); a file in lower case still ends its hierarchy.
        let b = parse(SIMPLE.replace("JOINT Spine", "JOINT motion Spine").as_bytes()).unwrap();
        assert_eq!(b.joints[1].name, "motion Spine");
        let b = parse(lower.replace("joint spine", "joint motion").as_bytes()).unwrap();
        assert_eq!(b.joints[1].name, "motion");
        let back = parse(to_string(&b, 6).unwrap().as_bytes()).unwrap();
        assert_eq!(back.joints, b.joints);
        // Malformed files are still refused, naming the line.
        for (from, to, line) in [
            ("HIERARCHY", "HIERARCHIES", 1),
            ("End Site", "End Sight", 10),
            ("End Site", "Ending Site", 10),
            ("Frames: 2", "Frame: 2", 17),
            ("Frames: 2", "Frames 2", 17),
            ("Frame Time: 0.0333333", "Frame Tim: 0.0333333", 18),
            ("Frame Time: 0.0333333", "FrameTime: 0.0333333", 18),
            ("Frame Time: 0.0333333", "Frame time:", 18),
            ("OFFSET 0 10 0", "OFFSETS 0 10 0", 8),
        ] {
            let e = err_of(&SIMPLE.replacen(from, to, 1));
            assert_eq!(e.line(), Some(line), "{to:?}: {e}");
        }
        // A `motion` that does not start its line is no keyword.
        let e = err_of(&SIMPLE.replace("}\nMOTION", "} motion"));
        assert!(e.to_string().contains("unexpected 'motion'"), "{e}");
    }

    #[test]
    fn hostile_frame_count_does_not_allocate() {
        let e = err_of(&SIMPLE.replace("Frames: 2", "Frames: 18446744073709551615"));
        assert!(e.to_string().contains("truncated"));
    }

    #[test]
    fn deep_nesting_without_recursion() {
        let depth = 20_000;
        let mut s = String::from("HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n");
        for d in 1..depth {
            s.push_str(&format!("JOINT j{d}\n{{\nOFFSET 0 1 0\nCHANNELS 1 Xrotation\n"));
        }
        s.push_str("End Site\n{\nOFFSET 0 1 0\n}\n");
        for _ in 0..depth {
            s.push_str("}\n");
        }
        s.push_str("MOTION\nFrames: 1\nFrame Time: 0.01\n");
        let vals: Vec<String> = (0..depth + 2).map(|_| "0".to_string()).collect();
        s.push_str(&vals.join(" "));
        let b = parse(s.as_bytes()).unwrap();
        assert_eq!(b.joints.len(), depth);
        assert_eq!(b.joints[depth - 1].parent, Some(depth - 2));
        let text = to_string(&b, 3).unwrap();
        assert_eq!(parse(text.as_bytes()).unwrap(), b);
    }

    #[test]
    fn writer_round_trips_exactly() {
        let b = parse(SIMPLE.as_bytes()).unwrap();
        let text = to_string(&b, 6).unwrap();
        assert!(text.contains("\tEnd Site\n"));
        assert!(!text.contains("-0.000000"));
        let back = parse(text.as_bytes()).unwrap();
        assert_eq!(back.joints, b.joints);
        assert_eq!(back.motion, b.motion);
        assert_eq!(back.frame_time, b.frame_time);
    }

    #[test]
    fn number_formatting() {
        let f = |v: f64, d: usize| {
            let mut s = String::new();
            fmt_num(&mut s, v, d);
            s
        };
        assert_eq!(f(1.5, 3), "1.500");
        assert_eq!(f(-0.00001, 3), "0");
        assert_eq!(f(-12.34567, 4), "-12.3457");
        assert_eq!(f(0.05, 1), "0.1");
        assert_eq!(f(-0.5, 0), "-1");
        assert_eq!(f(7.0, 0), "7");
        assert_eq!(f(1e20, 2), "100000000000000000000.00");
        assert_eq!(f(-0.25, 6), "-0.250000");
    }

    #[test]
    fn writer_refuses_an_empty_hierarchy() {
        assert!(BvhWriter::new(Vec::new(), &[], 0, 0.1, 3).is_err());
    }

    #[test]
    fn writer_refuses_what_it_could_not_read_back() {
        let b = parse(SIMPLE.as_bytes()).unwrap();
        let mut w = BvhWriter::new(Vec::new(), &b.joints, 1, b.frame_time, 3).unwrap();
        let mut row = vec![0.0; b.channel_count()];
        row[4] = f64::NAN;
        let e = w.frame(&row).unwrap_err();
        assert!(e.to_string().contains("frame 0, channel 4: NaN is not a finite number"), "{e}");
        row[4] = f64::INFINITY;
        assert!(w.frame(&row).is_err());
        row[4] = 1.0;
        w.frame(&row).unwrap();
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        assert_eq!(parse(text.as_bytes()).unwrap().frames, 1);
        let e = BvhWriter::new(Vec::new(), &b.joints, 1, 1e9, 3).err().unwrap();
        assert!(e.to_string().contains("frame time 1000000000 s"), "{e}");
    }

    #[test]
    fn validate_rejects_names_that_would_not_read_back() {
        for name in [" Upper Spine", "Upper  Spine", "Upper Spine ", "MOTION", "Spine MOTION"] {
            let mut b = parse(SIMPLE.as_bytes()).unwrap();
            b.joints[1].name = name.into();
            let e = b.validate().unwrap_err();
            assert!(e.to_string().contains("would not read back"), "{name:?}: {e}");
        }
        let mut b = parse(SIMPLE.as_bytes()).unwrap();
        b.joints[1].name = "Upper Spine".into();
        b.validate().unwrap();
        assert_eq!(parse(to_string(&b, 3).unwrap().as_bytes()).unwrap().joints[1].name, "Upper Spine");
        b.frame_time = 1e9;
        assert!(b.validate().unwrap_err().to_string().contains("frame time"));
    }

    #[test]
    fn frames_far_past_the_end_are_none() {
        // `t + 1` overflowed at `usize::MAX`: a panic in a debug build (a
        // release build wraps to the same None, so only `cargo test` without
        // `--release` tells the two apart).
        let j = BvhJoint {
            name: "R".into(),
            parent: None,
            offset: [0.0; 3],
            channels: vec![Channel::Xrotation],
            end_site: None,
        };
        let b = Bvh { joints: vec![j], frame_time: 0.1, frames: 1, motion: vec![0.5] };
        assert_eq!(b.frame(0), Some(&[0.5][..]));
        assert!(b.frame(1).is_none() && b.frame(usize::MAX).is_none());
    }

    #[test]
    fn validate_rejects_out_of_order_joints() {
        let mut b = parse(SIMPLE.as_bytes()).unwrap();
        b.joints.push(BvhJoint {
            name: "Late".into(),
            parent: Some(0),
            offset: [0.0; 3],
            channels: vec![],
            end_site: None,
        });
        b.validate().unwrap();
        // A child of Spine after a later sibling of Spine breaks depth-first order.
        b.joints.push(BvhJoint {
            name: "Bad".into(),
            parent: Some(1),
            offset: [0.0; 3],
            channels: vec![],
            end_site: None,
        });
        assert!(b.validate().unwrap_err().to_string().contains("depth-first"));
    }
}
