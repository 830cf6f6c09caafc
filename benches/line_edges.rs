//! The `line_edges` family on every backend in one run (see `benches/common`): PISALA's row
//! scan of a background-compensated floor-line frame. The whole PISALA detector is timed in
//! `benches/pipeline_pisala.rs`.

use criterion::{criterion_group, criterion_main, Criterion};

mod common;

fn line_edges(c: &mut Criterion) {
    common::family(c, "line_edges");
}

criterion_group!(benches, line_edges);
criterion_main!(benches);
