//! Pipelines: host code that chains the kernel families into the detectors the reference
//! papers describe. A pipeline holds no shader of its own.

pub mod lanes;
pub mod mav;
pub mod pedestrians;
pub mod pisala;
pub mod signs;
pub mod vehicles;

/// The middle value of `v` after sorting it in place (the upper one of an even count; 0 when
/// empty): the one median of the pipelines' fits and evaluations.
pub(crate) fn median_in_place(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
