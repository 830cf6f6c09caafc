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
    ("corners", include_str!("../shaders/corners.wgsl")),
    ("correlation", include_str!("../shaders/correlation.wgsl")),
    ("distance", include_str!("../shaders/distance.wgsl")),
    ("energy", include_str!("../shaders/energy.wgsl")),
    ("filter", include_str!("../shaders/filter.wgsl")),
    ("flow", include_str!("../shaders/flow.wgsl")),
    ("hough", include_str!("../shaders/hough.wgsl")),
    ("lane_marks", include_str!("../shaders/lane_marks.wgsl")),
    ("line_edges", include_str!("../shaders/line_edges.wgsl")),
    ("morphology", include_str!("../shaders/morphology.wgsl")),
    ("remap", include_str!("../shaders/remap.wgsl")),
    ("snake", include_str!("../shaders/snake.wgsl")),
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

/// One field of a kernel family's uniform parameters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UniformField {
    /// The field's name (the same on both sides).
    pub name: String,
    /// Offset from the start of the struct, bytes.
    pub offset: u32,
    /// Size, bytes.
    pub size: u32,
}

/// The uniform parameters of a kernel family: the struct bound as `var<uniform>` at group 0,
/// binding 0 of `shaders/<family>.wgsl`, or the `#[repr(C)]` struct the host fills for it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UniformLayout {
    /// The family.
    pub family: String,
    /// Size of the struct, bytes.
    pub size: u32,
    /// Its fields in order.
    pub fields: Vec<UniformField>,
}

/// The host side: the layout of the parameter struct every family's kernels are dispatched
/// with (one `#[repr(C)]`, `bytemuck::Pod` struct a family, its fields named as the WGSL
/// struct's). `tests/shaders.rs` checks each against [`shader_uniform_layout`].
pub fn host_uniform_layouts() -> Vec<UniformLayout> {
    use crate::dispatch::Uniform;
    vec![
        crate::canny::Params::layout(),
        crate::color::Params::layout(),
        crate::corners::Params::layout(),
        crate::correlation::Params::layout(),
        crate::flow::Params::layout(),
        crate::distance::Params::layout(),
        crate::energy::Params::layout(),
        crate::filter::Params::layout(),
        crate::hough::Params::layout(),
        crate::lane_marks::Params::layout(),
        crate::line_edges::Params::layout(),
        crate::morphology::Params::layout(),
        crate::remap::Params::layout(),
        crate::snake::Params::layout(),
        crate::stereo::Params::layout(),
        crate::symmetry::Params::layout(),
    ]
}

/// The shader side: naga's reflection of the uniform struct at group 0, binding 0 of
/// `family`'s expanded source (offsets and sizes as WGSL lays them out).
pub fn shader_uniform_layout(family: &str) -> Result<UniformLayout, String> {
    let src = source(family).ok_or_else(|| format!("no shader family `{family}`"))?;
    uniform_layout_of(family, &src)
}

/// naga's reflection of the uniform struct at group 0, binding 0 of the WGSL `src` (already
/// expanded), named `family`.
pub fn uniform_layout_of(family: &str, src: &str) -> Result<UniformLayout, String> {
    let src = src.to_string();
    let module = naga::front::wgsl::parse_str(&src)
        .map_err(|e| format!("{family}.wgsl: {}", e.emit_to_string(&src)))?;
    let mut layouter = naga::proc::Layouter::default();
    layouter
        .update(module.to_ctx())
        .map_err(|e| format!("{family}.wgsl: layout: {e}"))?;
    let (_, var) = module
        .global_variables
        .iter()
        .find(|(_, v)| {
            v.space == naga::AddressSpace::Uniform
                && v.binding
                    .as_ref()
                    .is_some_and(|b| b.group == 0 && b.binding == 0)
        })
        .ok_or_else(|| format!("{family}.wgsl: no uniform at group 0, binding 0"))?;
    let ty = &module.types[var.ty];
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        return Err(format!("{family}.wgsl: the uniform is not a struct"));
    };
    Ok(UniformLayout {
        family: family.to_string(),
        size: *span,
        fields: members
            .iter()
            .map(|m| UniformField {
                name: m.name.clone().unwrap_or_default(),
                offset: m.offset,
                size: layouter[m.ty].size,
            })
            .collect(),
    })
}
