//! The embedded WGSL sources, one per kernel family (`shaders/<family>.wgsl`), and the
//! helpers they share (`shaders/shared/<name>.wgsl`).
//!
//! A family source names a shared file with a line `#import <name>` (at the start of the
//! line, nothing else on it); [`source`] replaces it with that file's text, each shared file
//! at most once per source (a second `#import` of it becomes a blank line), as vello's shader
//! preprocessor does. Shared files may import others. The expanded source is what wgpu
//! compiles and what `tests/shaders.rs` validates with naga.

/// `(family name, WGSL source before expansion)` for every kernel family, as compiled into
/// the crate.
pub const SOURCES: &[(&str, &str)] = &[
    ("canny", include_str!("../shaders/canny.wgsl")),
    ("color", include_str!("../shaders/color.wgsl")),
    ("correlation", include_str!("../shaders/correlation.wgsl")),
    ("distance", include_str!("../shaders/distance.wgsl")),
    ("energy", include_str!("../shaders/energy.wgsl")),
    ("filter", include_str!("../shaders/filter.wgsl")),
    ("hough", include_str!("../shaders/hough.wgsl")),
    ("lane_marks", include_str!("../shaders/lane_marks.wgsl")),
    ("line_edges", include_str!("../shaders/line_edges.wgsl")),
    ("morphology", include_str!("../shaders/morphology.wgsl")),
    ("remap", include_str!("../shaders/remap.wgsl")),
    ("stereo", include_str!("../shaders/stereo.wgsl")),
    ("symmetry", include_str!("../shaders/symmetry.wgsl")),
];

/// `(name, WGSL)` of the shared helpers: `dispatch` (the linear invocation index), `u64`
/// (64-bit arithmetic on pairs of u32).
pub const SHARED: &[(&str, &str)] = &[
    ("dispatch", include_str!("../shaders/shared/dispatch.wgsl")),
    ("u64", include_str!("../shaders/shared/u64.wgsl")),
    (
        "union_find",
        include_str!("../shaders/shared/union_find.wgsl"),
    ),
];

/// The expanded WGSL source of `family` (its `#import` lines replaced), if the family exists.
pub fn source(family: &str) -> Option<String> {
    let raw = SOURCES
        .iter()
        .find(|(n, _)| *n == family)
        .map(|(_, s)| *s)?;
    // Embedded sources only name embedded shared files (tests/shaders.rs checks each one).
    expand(raw).ok()
}

/// Expands the `#import` lines of `wgsl` (see the module docs); an unknown name is an error
/// naming it.
pub fn expand(wgsl: &str) -> Result<String, String> {
    let mut done: Vec<&str> = Vec::new();
    let mut out = String::with_capacity(wgsl.len() + 1024);
    expand_into(wgsl, &mut done, &mut out, 0)?;
    Ok(out)
}

fn expand_into<'a>(
    wgsl: &str,
    done: &mut Vec<&'a str>,
    out: &mut String,
    depth: usize,
) -> Result<(), String> {
    if depth > 8 {
        return Err("#import nested more than 8 deep".into());
    }
    for line in wgsl.lines() {
        let Some(name) = line.strip_prefix("#import ") else {
            out.push_str(line);
            out.push('\n');
            continue;
        };
        let name = name.trim();
        let (key, text): (&'a str, &'a str) = SHARED
            .iter()
            .find(|(n, _)| *n == name)
            .copied()
            .ok_or_else(|| format!("#import {name}: no shaders/shared/{name}.wgsl"))?;
        if done.contains(&key) {
            out.push('\n');
            continue;
        }
        done.push(key);
        expand_into(text, done, out, depth + 1)?;
    }
    Ok(())
}

/// Parses and validates `wgsl` with naga (no GPU needed) after expanding its `#import`
/// lines; the error text names the line.
pub fn validate(family: &str, wgsl: &str) -> Result<(), String> {
    let wgsl = expand(wgsl).map_err(|e| format!("{family}.wgsl: {e}"))?;
    let module = naga::front::wgsl::parse_str(&wgsl)
        .map_err(|e| format!("{family}.wgsl: {}", e.emit_to_string(&wgsl)))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| format!("{family}.wgsl: {}", e.emit_to_string(&wgsl)))?;
    Ok(())
}
