//! The embedded WGSL sources, one per kernel family (`shaders/<family>.wgsl`).

/// `(family name, WGSL source)` for every kernel family, as compiled into the crate.
pub const SOURCES: &[(&str, &str)] = &[
    ("canny", include_str!("../shaders/canny.wgsl")),
    ("color", include_str!("../shaders/color.wgsl")),
    ("correlation", include_str!("../shaders/correlation.wgsl")),
    ("distance", include_str!("../shaders/distance.wgsl")),
    ("energy", include_str!("../shaders/energy.wgsl")),
    ("filter", include_str!("../shaders/filter.wgsl")),
    ("hough", include_str!("../shaders/hough.wgsl")),
    ("line_edges", include_str!("../shaders/line_edges.wgsl")),
    ("morphology", include_str!("../shaders/morphology.wgsl")),
    ("remap", include_str!("../shaders/remap.wgsl")),
    ("stereo", include_str!("../shaders/stereo.wgsl")),
    ("symmetry", include_str!("../shaders/symmetry.wgsl")),
];

/// The WGSL source of `family`, if it exists.
pub fn source(family: &str) -> Option<&'static str> {
    SOURCES.iter().find(|(n, _)| *n == family).map(|(_, s)| *s)
}

/// Parses and validates `wgsl` with naga (no GPU needed); the error text names the line.
pub fn validate(family: &str, wgsl: &str) -> Result<(), String> {
    let module = naga::front::wgsl::parse_str(wgsl)
        .map_err(|e| format!("{family}.wgsl: {}", e.emit_to_string(wgsl)))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| format!("{family}.wgsl: {}", e.emit_to_string(wgsl)))?;
    Ok(())
}
