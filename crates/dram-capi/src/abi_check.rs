//! Checks that the committed header `include/dram.h` declares exactly the
//! functions this crate exports, with the same parameter types, names and
//! order and the same return types, the same status values, the same
//! weight-precision values, and the same ABI version; and that every exported function runs under the panic guard
//! with its own name (each is then made to panic at entry, and must return
//! `DRAM_STATUS_PANIC`).
//!
//! Both sides are parsed from text: the header's prototypes, and each
//! `#[unsafe(no_mangle)] pub [unsafe] extern "C" fn` of `src/*.rs`, whose
//! Rust types are mapped to C (`*const f32` is `const float *`, `usize` is
//! `size_t`, ...). Types are compared in a canonical form (`const T *` is
//! `T const *`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A function: return type and `(type, name)` parameters, types canonical.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Signature {
    ret: String,
    params: Vec<(String, String)>,
}

/// The declarations of one side.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Abi {
    functions: BTreeMap<String, Signature>,
    statuses: Vec<(String, i64)>,
    version: u32,
    /// `DRAM_WEIGHTS_<NAME>` values.
    weights: Vec<(String, u32)>,
}

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn header_path() -> PathBuf {
    crate_dir().join("../../include/dram.h")
}

/// `/* */` and `//` comments replaced by a space (string literals are not
/// special: neither side has comment markers inside strings that matter).
fn strip_comments(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let b = s.as_bytes();
    let mut i = 0;
    let mut in_str = false;
    while i < b.len() {
        if in_str {
            if b[i] == b'\\' && i + 1 < b.len() {
                out.push(b[i] as char);
                out.push(b[i + 1] as char);
                i += 2;
                continue;
            }
            in_str = b[i] != b'"';
            out.push(b[i] as char);
            i += 1;
        } else if b[i..].starts_with(b"/*") {
            let end = s[i + 2..].find("*/").map_or(b.len(), |e| i + 2 + e + 2);
            out.push(' ');
            i = end;
        } else if b[i..].starts_with(b"//") {
            let end = s[i..].find('\n').map_or(b.len(), |e| i + e);
            out.push(' ');
            i = end;
        } else {
            in_str = b[i] == b'"';
            out.push(b[i] as char);
            i += 1;
        }
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// A C type in canonical form: identifiers and `*`, a leading `const`
/// moved after the base type, single spaces.
fn canonical_c(t: &str) -> String {
    let mut toks: Vec<String> = Vec::new();
    let mut cur = String::new();
    for c in t.chars() {
        if is_ident(c) {
            cur.push(c);
        } else {
            if !cur.is_empty() {
                toks.push(std::mem::take(&mut cur));
            }
            if c == '*' {
                toks.push("*".into());
            }
        }
    }
    if !cur.is_empty() {
        toks.push(cur);
    }
    if toks.first().map(String::as_str) == Some("const") && toks.len() > 1 {
        toks.remove(0);
        toks.insert(1, "const".into());
    }
    toks.join(" ")
}

/// The canonical C type of a Rust FFI type.
fn rust_to_c(t: &str) -> Result<String, String> {
    let t = t.trim();
    if let Some(rest) = t.strip_prefix("*const ") {
        return Ok(format!("{} const *", rust_to_c(rest)?));
    }
    if let Some(rest) = t.strip_prefix("*mut ") {
        return Ok(format!("{} *", rust_to_c(rest)?));
    }
    let base = match t {
        "f32" => "float",
        "f64" => "double",
        "u8" => "uint8_t",
        "i32" => "int32_t",
        "u32" => "uint32_t",
        "u64" => "uint64_t",
        "usize" => "size_t",
        "c_char" => "char",
        "DramModel" | "DramSession" | "DramStatus" => t,
        _ => return Err(format!("no C type for the Rust type `{t}`")),
    };
    Ok(base.to_string())
}

/// The text from `open` (an opening parenthesis) to its matching `)`, exclusive.
fn parenthesized(s: &str, open: usize) -> Result<(&str, usize), String> {
    let mut depth = 0;
    for (i, c) in s[open..].char_indices() {
        match c {
            '(' => depth += 1,
            ')' => {
                depth -= 1;
                if depth == 0 {
                    return Ok((&s[open + 1..open + i], open + i + 1));
                }
            }
            _ => {}
        }
    }
    Err("unbalanced parentheses".into())
}

fn parse_header(text: &str) -> Result<Abi, String> {
    let text = strip_comments(text);
    let mut version = None;
    let mut weights = Vec::new();
    let mut body = String::new();
    for line in text.lines() {
        let l = line.trim();
        if let Some(v) = l.strip_prefix("#define DRAM_WEIGHTS_") {
            let (name, value) = v.split_once(' ').ok_or_else(|| format!("{l:?}: no value"))?;
            weights.push((name.to_string(), value.trim().parse::<u32>().map_err(|e| format!("{l:?}: {e}"))?));
        }
        if let Some(v) = l.strip_prefix("#define DRAM_ABI_VERSION") {
            version = Some(v.trim().parse::<u32>().map_err(|e| format!("DRAM_ABI_VERSION {v:?}: {e}"))?);
        }
        if !l.starts_with('#') {
            body.push_str(line);
            body.push('\n');
        }
    }
    let version = version.ok_or("no `#define DRAM_ABI_VERSION`")?;
    // The status enum.
    let start = body.find("typedef enum DramStatus {").ok_or("no `typedef enum DramStatus {`")?;
    let end = start + body[start..].find("} DramStatus;").ok_or("no `} DramStatus;`")?;
    let mut statuses = Vec::new();
    for item in body[start + "typedef enum DramStatus {".len()..end].split(',') {
        let item = item.trim();
        if item.is_empty() {
            continue;
        }
        let (name, value) = item.split_once('=').ok_or_else(|| format!("enumerator without a value: {item:?}"))?;
        let value = value.trim().parse::<i64>().map_err(|e| format!("{item:?}: {e}"))?;
        statuses.push((name.trim().to_string(), value));
    }
    for t in ["DramModel", "DramSession"] {
        if !body.contains(&format!("typedef struct {t} {t};")) {
            return Err(format!("no opaque `typedef struct {t} {t};`"));
        }
    }
    // The prototypes: every `dram_...(`, its return type back to the previous `;`, `{` or `}`.
    let mut functions = BTreeMap::new();
    let mut at = 0;
    while let Some(off) = body[at..].find("dram_") {
        let name_start = at + off;
        let name_len = body[name_start..].find(|c: char| !is_ident(c)).unwrap_or(body.len() - name_start);
        let name = &body[name_start..name_start + name_len];
        let after = body[name_start + name_len..].trim_start();
        if name_start > 0 && body[..name_start].ends_with(is_ident) || !after.starts_with('(') {
            at = name_start + name_len;
            continue;
        }
        let open = body.len() - after.len();
        let (params, close) = parenthesized(&body, open)?;
        if !body[close..].trim_start().starts_with(';') {
            return Err(format!("`{name}(...)` is not followed by `;`"));
        }
        let ret_start = body[..name_start].rfind([';', '{', '}']).map_or(0, |i| i + 1);
        let ret = canonical_c(&body[ret_start..name_start]);
        let mut ps = Vec::new();
        if params.trim() != "void" {
            for p in params.split(',') {
                let p = p.trim();
                let name_at = p.rfind(|c: char| !is_ident(c)).map_or(0, |i| i + 1);
                ps.push((canonical_c(&p[..name_at]), p[name_at..].to_string()));
            }
        }
        if functions.insert(name.to_string(), Signature { ret, params: ps }).is_some() {
            return Err(format!("`{name}` is declared twice"));
        }
        at = close;
    }
    Ok(Abi { functions, statuses, version, weights })
}

/// The exported functions of the Rust sources `(file name, text)`, and the
/// `DramStatus` variants; each function must enter the guard under its own name.
fn parse_rust(files: &[(String, String)]) -> Result<Abi, String> {
    let mut functions = BTreeMap::new();
    let mut statuses = Vec::new();
    for (file, text) in files {
        let text = strip_comments(text);
        let mut at = 0;
        while let Some(off) = text[at..].find("extern \"C\" fn ") {
            let kw = at + off;
            let before = text[..kw].trim_end();
            let before = before.strip_suffix("unsafe").unwrap_or(before).trim_end();
            let before = before.strip_suffix("pub").ok_or(format!("{file}: an extern fn that is not `pub`"))?;
            if !before.trim_end().ends_with("#[unsafe(no_mangle)]") {
                return Err(format!("{file}: an extern \"C\" fn without `#[unsafe(no_mangle)]`"));
            }
            let name_start = kw + "extern \"C\" fn ".len();
            let open = name_start + text[name_start..].find('(').ok_or("no `(`")?;
            let name = text[name_start..open].trim().to_string();
            let (params, close) = parenthesized(&text, open)?;
            let brace = close + text[close..].find('{').ok_or("no body")?;
            let ret = match text[close..brace].trim().strip_prefix("->") {
                Some(r) => rust_to_c(r)?,
                None => "void".into(),
            };
            let mut ps = Vec::new();
            for p in params.split(',').map(str::trim).filter(|p| !p.is_empty()) {
                let (n, t) = p.split_once(':').ok_or_else(|| format!("{file}: `{name}` parameter {p:?}"))?;
                ps.push((rust_to_c(t).map_err(|e| format!("{file}: `{name}`: {e}"))?, n.trim().to_string()));
            }
            let guard_at = brace + text[brace..].find("guard::").ok_or(format!("{file}: `{name}` has no guard"))?;
            let g = &text[guard_at..];
            let own = ["call", "call_quiet", "value"].iter().any(|k| g.starts_with(&format!("guard::{k}(\"{name}\"")));
            if !own {
                return Err(format!("{file}: `{name}` does not enter the guard first, under its own name"));
            }
            if functions.insert(name.clone(), Signature { ret, params: ps }).is_some() {
                return Err(format!("`{name}` is defined twice"));
            }
            at = brace;
        }
        if let Some(start) = text.find("pub enum DramStatus {") {
            let body_start = start + "pub enum DramStatus {".len();
            let end = body_start + text[body_start..].find('}').ok_or("unclosed enum")?;
            for item in text[body_start..end].split(',').map(str::trim).filter(|i| !i.is_empty()) {
                let (n, v) = item.split_once('=').ok_or_else(|| format!("variant without a value: {item:?}"))?;
                statuses.push((n.trim().to_string(), v.trim().parse::<i64>().map_err(|e| format!("{item:?}: {e}"))?));
            }
        }
    }
    // C names of the variants (checked against `c_name` below).
    let statuses = statuses
        .into_iter()
        .map(|(n, v)| {
            let s = crate::DramStatus::from_value(v as i32)
                .ok_or_else(|| format!("{n} = {v} is not in DramStatus::ALL"))?;
            if format!("{s:?}") != n {
                return Err(format!("variant {n} = {v}, but DramStatus::ALL has {s:?} there"));
            }
            Ok((s.c_name().to_string(), v))
        })
        .collect::<Result<Vec<_>, String>>()?;
    if statuses.len() != crate::DramStatus::ALL.len() {
        return Err(format!("DramStatus has {} variants, ALL lists {}", statuses.len(), crate::DramStatus::ALL.len()));
    }
    let weights = crate::model::WEIGHT_PRECISIONS.iter().map(|(n, v, _)| (n.to_string(), *v)).collect();
    Ok(Abi { functions, statuses, version: crate::DRAM_ABI_VERSION, weights })
}

fn rust_sources() -> Vec<(String, String)> {
    let dir = crate_dir().join("src");
    let mut files: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        // The checker itself holds the patterns it looks for, as strings.
        .filter(|p| file_name(p) != "abi_check.rs")
        .map(|p: PathBuf| (file_name(&p), std::fs::read_to_string(&p).unwrap()))
        .collect();
    files.sort();
    files
}

fn file_name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// Every difference between the header and the code, one per line.
fn differences(header: &Abi, code: &Abi) -> Vec<String> {
    let mut d = Vec::new();
    if header.version != code.version {
        d.push(format!("DRAM_ABI_VERSION is {} in dram.h, {} in the code", header.version, code.version));
    }
    if header.weights != code.weights {
        d.push(format!("weight precisions differ:\n  dram.h: {:?}\n  code:   {:?}", header.weights, code.weights));
    }
    if header.statuses != code.statuses {
        d.push(format!("status values differ:\n  dram.h: {:?}\n  code:   {:?}", header.statuses, code.statuses));
    }
    for (name, sig) in &code.functions {
        match header.functions.get(name) {
            None => d.push(format!("`{name}` is exported but not declared in dram.h")),
            Some(h) if h != sig => d.push(format!("`{name}` differs:\n  dram.h: {h:?}\n  code:   {sig:?}")),
            Some(_) => {}
        }
    }
    for name in header.functions.keys() {
        if !code.functions.contains_key(name) {
            d.push(format!("`{name}` is declared in dram.h but not exported"));
        }
    }
    d
}

/// A C translation unit that includes `dram.h` and states, as compile-time
/// checks a C (or C++) compiler evaluates, what the Rust side of the ABI is:
/// the value of every status and the size of `DramStatus`, the widths of
/// `size_t`, pointers, `float` and `double`, `DRAM_ABI_VERSION`, every
/// `DRAM_WEIGHTS_*`, and each exported function's type (a pointer to the
/// header's declaration initialises a pointer of the Rust signature's C
/// type, which a compiler refuses for any difference of a parameter's type,
/// width, constness or position, or of the return type).
fn c_conformance_unit(code: &Abi) -> String {
    let mut c = String::from("#include \"dram.h\"\n#include <stddef.h>\n#include <stdint.h>\n");
    c.push_str("#ifdef __cplusplus\n#define DRAM_CHECK(e) static_assert(e, #e)\n");
    c.push_str("#else\n#define DRAM_CHECK(e) _Static_assert(e, #e)\n#endif\n");
    let sizes = [
        ("DramStatus", size_of::<crate::DramStatus>()),
        ("size_t", size_of::<usize>()),
        ("void *", size_of::<*const u8>()),
        ("DramModel *", size_of::<*const crate::DramModel>()),
        ("float", size_of::<f32>()),
        ("double", size_of::<f64>()),
        ("uint64_t", size_of::<u64>()),
    ];
    for (t, n) in sizes {
        c.push_str(&format!("DRAM_CHECK(sizeof({t}) == {n});\n"));
    }
    for s in crate::DramStatus::ALL {
        c.push_str(&format!("DRAM_CHECK({} == {});\n", s.c_name(), s as i32));
    }
    c.push_str(&format!("DRAM_CHECK(DRAM_ABI_VERSION == {});\n", code.version));
    for (name, v) in &code.weights {
        c.push_str(&format!("DRAM_CHECK(DRAM_WEIGHTS_{name} == {v});\n"));
    }
    for (name, sig) in &code.functions {
        let params = if sig.params.is_empty() {
            "void".to_string()
        } else {
            sig.params.iter().map(|(t, _)| t.as_str()).collect::<Vec<_>>().join(", ")
        };
        c.push_str(&format!("{} (*const dram_check_{name})({params}) = &{name};\n", sig.ret));
    }
    c
}

/// The system C compiler (`$CC`, else `cc`, else `gcc`), if there is one.
fn c_compiler() -> Option<String> {
    let candidates = std::env::var("CC").ok().into_iter().chain(["cc".to_string(), "gcc".to_string()]);
    candidates
        .into_iter()
        .find(|c| std::process::Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()))
}

/// Compiles `unit` (C11, or C++11 with `cplusplus`) against the header in
/// `include`, warnings as errors; `Err` has the compiler's messages.
fn compile_unit(cc: &str, include: &Path, unit: &str, dir: &Path, cplusplus: bool) -> Result<(), String> {
    let src = dir.join(if cplusplus { "abi.cc" } else { "abi.c" });
    std::fs::write(&src, unit).map_err(|e| e.to_string())?;
    let mut cmd = std::process::Command::new(cc);
    if cplusplus {
        cmd.args(["-x", "c++", "-std=c++11"]);
    } else {
        cmd.args(["-std=c11", "-Wpedantic"]);
    }
    cmd.args(["-Wall", "-Wextra", "-Werror", "-fsyntax-only", "-I"]).arg(include).arg(&src);
    let out = cmd.output().map_err(|e| format!("{cc}: {e}"))?;
    if out.status.success() { Ok(()) } else { Err(String::from_utf8_lossy(&out.stderr).into_owned()) }
}

/// The exported functions whose guard leaves the last error as it is
/// (`guard::call_quiet` and `guard::value`).
fn quiet_functions(files: &[(String, String)]) -> std::collections::BTreeSet<String> {
    let mut quiet = std::collections::BTreeSet::new();
    for (_, text) in files {
        for kind in ["guard::call_quiet(\"", "guard::value(\""] {
            for (at, _) in text.match_indices(kind) {
                let rest = &text[at + kind.len()..];
                quiet.insert(rest[..rest.find('"').unwrap_or(0)].to_string());
            }
        }
    }
    quiet
}

/// The functions a document names in its sentence on the calls that
/// "leave it as it is" (the last error).
fn documented_quiet(doc: &str) -> Result<std::collections::BTreeSet<String>, String> {
    // One line of words (a C comment's line breaks and ` * ` margins dropped).
    let doc = doc.split_whitespace().filter(|w| *w != "*").collect::<Vec<_>>().join(" ");
    let at = doc.find("leave it as it is").ok_or("no sentence on the calls that \"leave it as it is\"")?;
    let start = doc[..at].rfind(['.', ';']).map_or(0, |i| i + 1);
    let sentence = &doc[start..at];
    Ok(sentence
        .match_indices("dram_")
        .filter(|(i, _)| *i == 0 || !sentence[..*i].ends_with(is_ident))
        .map(|(i, _)| sentence[i..].chars().take_while(|c| is_ident(*c)).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guard::hooks;
    use crate::*;
    use std::ptr::{null, null_mut};

    fn header_text() -> String {
        std::fs::read_to_string(header_path()).unwrap_or_else(|e| panic!("{}: {e}", header_path().display()))
    }

    #[test]
    fn header_matches_the_code() {
        let header = parse_header(&header_text()).unwrap();
        let code = parse_rust(&rust_sources()).unwrap();
        assert!(code.functions.len() >= 20, "found only {:?}", code.functions.keys());
        let d = differences(&header, &code);
        assert!(d.is_empty(), "include/dram.h does not match crates/dram-capi/src:\n{}", d.join("\n"));
        assert_eq!(header.version, dram_abi_version());
        // Spot checks of the parse itself.
        let step = &code.functions["dram_session_step_batch"];
        assert_eq!(step.params[1], ("DramSession * const *".to_string(), "sessions".to_string()));
        assert_eq!(step.params[3], ("float const *".to_string(), "avatar_audio".to_string()));
        assert_eq!(code.functions["dram_abi_version"], Signature { ret: "uint32_t".into(), params: vec![] });
    }

    /// The check fails when either side drifts.
    #[test]
    fn drift_is_detected() {
        let text = header_text();
        let code = parse_rust(&rust_sources()).unwrap();
        let mutations: [(&str, &str); 8] = [
            ("#define DRAM_WEIGHTS_INT8 2", "#define DRAM_WEIGHTS_INT8 3"),
            ("size_t pose_out_len);", "int pose_out_len);"),
            ("float *pose_out, size_t pose_out_len);", "size_t pose_out_len, float *pose_out);"),
            ("DramStatus dram_session_frames(const DramSession *session, uint64_t *frames);", ""),
            ("DRAM_STATUS_POISONED = 11", "DRAM_STATUS_POISONED = 12"),
            ("#define DRAM_ABI_VERSION 1", "#define DRAM_ABI_VERSION 2"),
            ("const DramModel *model, double *fps", "DramModel *model, double *fps"),
            ("DramSession *const *sessions", "DramSession **sessions"),
        ];
        for (from, to) in mutations {
            assert!(text.contains(from), "{from:?} is not in the header any more");
            let h = parse_header(&text.replacen(from, to, 1)).unwrap();
            assert!(!differences(&h, &code).is_empty(), "replacing {from:?} by {to:?} went unnoticed");
        }
        // An extra declaration, and code-side drift.
        let h =
            parse_header(&text.replace("#ifdef __cplusplus\n}", "DramStatus dram_extra(void);\n#ifdef __cplusplus\n}"))
                .unwrap();
        assert!(differences(&h, &code).iter().any(|d| d.contains("dram_extra")));
        let header = parse_header(&text).unwrap();
        let mut files = rust_sources();
        let (_, session) = files.iter_mut().find(|(n, _)| n == "session.rs").unwrap();
        *session = session.replacen("frames: *mut u64)", "frames: *mut usize)", 1);
        assert!(!differences(&header, &parse_rust(&files).unwrap()).is_empty());
        let mut files = rust_sources();
        let (_, model) = files.iter_mut().find(|(n, _)| n == "model.rs").unwrap();
        *model = model.replacen("guard::call(\"dram_model_fps\"", "guard::call(\"dram_model_kind\"", 1);
        assert!(parse_rust(&files).unwrap_err().contains("dram_model_fps"));
    }

    #[test]
    fn canonical_types() {
        assert_eq!(canonical_c("const float *"), "float const *");
        assert_eq!(canonical_c("float const*"), "float const *");
        assert_eq!(canonical_c("DramSession *const *"), "DramSession * const *");
        assert_eq!(rust_to_c("*const *mut DramSession").unwrap(), "DramSession * const *");
        assert_eq!(rust_to_c("*mut *mut DramModel").unwrap(), "DramModel * *");
        assert_eq!(canonical_c("DramModel **"), "DramModel * *");
        assert!(rust_to_c("String").is_err());
    }

    /// Every exported function, made to panic at its entry, returns
    /// `DRAM_STATUS_PANIC` (or its fallback value) instead of aborting the
    /// process; the table covers every function the source exports.
    #[test]
    fn every_entry_point_catches_a_panic() {
        let code = parse_rust(&rust_sources()).unwrap();
        type Call = fn() -> DramStatus;
        macro_rules! entry {
            ($name:literal, $call:expr) => {
                (
                    $name,
                    (|| {
                        // Safety: the armed hook panics at the guard's entry,
                        // before any argument (all NULL or 0 here) is read.
                        unsafe { $call }
                    }) as Call,
                )
            };
        }
        let table: Vec<(&str, Call)> = vec![
            ("dram_abi_version", || {
                if dram_abi_version() == DRAM_ABI_VERSION { DramStatus::Panic } else { DramStatus::Ok }
            }),
            (
                "dram_last_error_length",
                || if dram_last_error_length() == 0 { DramStatus::Panic } else { DramStatus::Ok },
            ),
            entry!("dram_last_error", dram_last_error(null_mut(), 0, null_mut())),
            entry!("dram_status_name", dram_status_name(0, null_mut(), 0, null_mut())),
            entry!("dram_simd_tier", dram_simd_tier(null_mut(), 0, null_mut())),
            entry!("dram_model_load", dram_model_load(null(), null_mut())),
            entry!("dram_model_load_from_memory", dram_model_load_from_memory(null(), 0, null_mut())),
            entry!("dram_model_free", dram_model_free(null_mut())),
            entry!("dram_model_with_weight_precision", dram_model_with_weight_precision(null(), 0, null_mut())),
            entry!("dram_model_weight_precision", dram_model_weight_precision(null(), null_mut())),
            entry!("dram_model_dims", dram_model_dims(null(), null_mut(), null_mut(), null_mut())),
            entry!("dram_model_fps", dram_model_fps(null(), null_mut())),
            entry!("dram_model_kind", dram_model_kind(null(), null_mut(), 0, null_mut())),
            entry!("dram_model_variant", dram_model_variant(null(), null_mut(), 0, null_mut())),
            entry!("dram_model_joint_name", dram_model_joint_name(null(), 0, null_mut(), 0, null_mut())),
            entry!("dram_pose_interpolate", dram_pose_interpolate(null(), null(), 0, null(), 0, 0.0, null_mut(), 0)),
            entry!("dram_session_new", dram_session_new(null(), null_mut())),
            entry!("dram_session_clone", dram_session_clone(null(), null_mut())),
            entry!("dram_session_free", dram_session_free(null_mut())),
            entry!("dram_session_reset", dram_session_reset(null(), null_mut(), null(), 0)),
            entry!(
                "dram_session_step",
                dram_session_step(null(), null_mut(), null(), 0, null(), 0, null(), 0, null_mut(), 0)
            ),
            entry!(
                "dram_session_step_observed",
                dram_session_step_observed(
                    null(),
                    null_mut(),
                    null(),
                    0,
                    null(),
                    0,
                    null(),
                    0,
                    null(),
                    0,
                    null_mut(),
                    0,
                )
            ),
            entry!(
                "dram_session_step_batch",
                dram_session_step_batch(
                    null(),
                    null(),
                    0,
                    null(),
                    0,
                    null(),
                    0,
                    null(),
                    0,
                    null(),
                    0,
                    null(),
                    0,
                    null_mut(),
                    0,
                )
            ),
            entry!("dram_session_frames", dram_session_frames(null(), null_mut())),
            entry!("dram_session_delta", dram_session_delta(null(), null(), null_mut(), 0)),
        ];
        let names: Vec<&str> = table.iter().map(|(n, _)| *n).collect();
        let exported: Vec<&str> = code.functions.keys().map(String::as_str).collect();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(sorted, exported, "the table must list every exported function");
        for (name, call) in table {
            // Something in the last error, so that the length fallback (0) is distinguishable.
            crate::last_error::set("before", "x");
            hooks::panic_at(name);
            assert_eq!(call(), DramStatus::Panic, "{name}");
            assert!(!hooks::armed(), "{name} did not pass through its guard");
            let quiet = ["dram_last_error", "dram_status_name", "dram_last_error_length", "dram_abi_version"];
            if !quiet.contains(&name) {
                let e = crate::testing::last_error();
                assert!(e.starts_with(&format!("{name}: panic inside dram")) && e.contains("forced panic"), "{e}");
            }
        }
    }

    /// The header as a C and a C++ compiler read it agrees with the Rust
    /// side (see `c_conformance_unit`); a header that drifts in a width, a
    /// type or a value no longer compiles. Skipped without a C compiler.
    #[test]
    fn a_c_compiler_reads_the_header_as_the_rust_side_defines_the_abi() {
        let Some(cc) = c_compiler() else {
            eprintln!("SKIPPED: no C compiler ($CC, cc or gcc) to compile dram.h with");
            return;
        };
        let code = parse_rust(&rust_sources()).unwrap();
        let unit = c_conformance_unit(&code);
        assert!(unit.matches("(*const dram_check_").count() == code.functions.len());
        let dir = crate::testing::temp_dir("abi-cc");
        let include = header_path().parent().unwrap().to_path_buf();
        compile_unit(&cc, &include, &unit, &dir, false).unwrap_or_else(|e| panic!("{cc}, C11:\n{e}\n{unit}"));
        // A C++ compiler where there is one (Unreal includes the header from C++).
        let cxx = if cc.contains("gcc") { cc.replace("gcc", "g++") } else { "c++".to_string() };
        if std::process::Command::new(&cxx).arg("--version").output().is_ok_and(|o| o.status.success()) {
            compile_unit(&cxx, &include, &unit, &dir, true).unwrap_or_else(|e| panic!("{cxx}, C++11:\n{e}\n{unit}"));
        }
        // The compiler catches drift of the header the text comparison relies on.
        let text = header_text();
        let mutations = [
            (
                "float phase, float *pose_out, size_t pose_out_len);",
                "float phase, float *pose_out, uint32_t pose_out_len);",
            ),
            (
                "DramStatus dram_session_frames(const DramSession *session, uint64_t *frames);",
                "DramStatus dram_session_frames(const DramSession *session, uint32_t *frames);",
            ),
            ("int32_t status, char *buf", "int64_t status, char *buf"),
            ("DRAM_STATUS_POISONED = 11", "DRAM_STATUS_POISONED = 12"),
            ("#define DRAM_WEIGHTS_F16 1", "#define DRAM_WEIGHTS_F16 3"),
        ];
        let mutated_dir = dir.join("mutated");
        std::fs::create_dir_all(&mutated_dir).unwrap();
        for (from, to) in mutations {
            assert!(text.contains(from), "{from:?} is not in the header any more");
            std::fs::write(mutated_dir.join("dram.h"), text.replacen(from, to, 1)).unwrap();
            assert!(
                compile_unit(&cc, &mutated_dir, &unit, &dir, false).is_err(),
                "replacing {from:?} by {to:?} still compiles"
            );
        }
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// The header and the README name exactly the calls that leave the last
    /// error as it is: those whose guard does not report (`dram_abi_version`
    /// was missing from both: it returns a value, and never cleared the error).
    #[test]
    fn the_documents_name_every_call_that_keeps_the_last_error() {
        let quiet = quiet_functions(&rust_sources());
        assert!(quiet.contains("dram_last_error") && quiet.contains("dram_abi_version"), "{quiet:?}");
        let readme = std::fs::read_to_string(crate_dir().join("README.md")).unwrap();
        for (doc, text) in [("include/dram.h", header_text()), ("crates/dram-capi/README.md", readme)] {
            assert_eq!(documented_quiet(&text).unwrap(), quiet, "{doc}");
        }
    }

    /// The README's status table and its C# enum give every status its
    /// value, its C# `AbiVersion` is `DRAM_ABI_VERSION`, and its summary of a
    /// failed call states the header's exception (out-handles set to NULL).
    #[test]
    fn the_readme_agrees_with_the_abi() {
        let readme = std::fs::read_to_string(crate_dir().join("README.md")).unwrap();
        let table: Vec<(String, i32)> = readme
            .lines()
            .filter_map(|l| {
                let cells: Vec<&str> = l.split('|').map(str::trim).collect();
                let name = cells.get(1)?.strip_prefix("`DRAM_STATUS_")?.strip_suffix('`')?;
                Some((format!("DRAM_STATUS_{name}"), cells.get(2)?.parse().ok()?))
            })
            .collect();
        let want: Vec<(String, i32)> = DramStatus::ALL.iter().map(|s| (s.c_name().to_string(), *s as i32)).collect();
        assert_eq!(table, want, "the README's status table");
        let start = readme.find("public enum DramStatus : int {").unwrap();
        let body = &readme[start..start + readme[start..].find('}').unwrap()];
        let body = body.trim_start_matches("public enum DramStatus : int {");
        let csharp: Vec<(String, i32)> = body
            .split(',')
            .filter_map(|i| i.split_once('='))
            .map(|(n, v)| (n.trim().to_string(), v.trim().parse().unwrap()))
            .collect();
        let want: Vec<(String, i32)> = DramStatus::ALL.iter().map(|s| (format!("{s:?}"), *s as i32)).collect();
        assert_eq!(csharp, want, "the README's C# enum");
        assert!(readme.contains(&format!("public const uint AbiVersion = {DRAM_ABI_VERSION};")));
        let words = |t: &str| t.split_whitespace().filter(|w| *w != "*").collect::<Vec<_>>().join(" ");
        assert!(words(&header_text()).contains("out-handles are set to NULL"));
        assert!(words(&readme).contains("out-handles are set to NULL"), "the README omits the header's exception");
    }

    /// Every call with an out-handle sets it to NULL when it fails, as the
    /// header says.
    #[test]
    fn failed_calls_set_their_out_handles_to_null() {
        use crate::testing::{ModelHandle, SessionHandle, tiny_model};
        let h = ModelHandle::from_model(&tiny_model(dram_model::Kind::Dram, dram_model::Variant::Tcn, 1));
        let s = SessionHandle::new(&h);
        let (mut m, mut t) = (std::ptr::dangling_mut::<DramModel>(), std::ptr::dangling_mut::<DramSession>());
        // Safety: NULL or live handles; valid out-pointers; the session is
        // passed as a model only for its tag to be read.
        unsafe {
            assert_eq!(dram_model_load(null(), &mut m), DramStatus::NullPointer);
            assert!(m.is_null());
            m = std::ptr::dangling_mut();
            assert_eq!(dram_model_load_from_memory(null(), 4, &mut m), DramStatus::NullPointer);
            assert!(m.is_null());
            m = std::ptr::dangling_mut();
            assert_eq!(dram_model_with_weight_precision(s.0.cast(), 0, &mut m), DramStatus::InvalidHandle);
            assert!(m.is_null());
            assert_eq!(dram_session_new(null(), &mut t), DramStatus::NullPointer);
            assert!(t.is_null());
            t = std::ptr::dangling_mut();
            assert_eq!(dram_session_clone(h.0.cast(), &mut t), DramStatus::InvalidHandle);
            assert!(t.is_null());
        }
    }
}
