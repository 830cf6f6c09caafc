//! The `lane_marks` family on every backend in one run (see `benches/common`): the Sobel
//! derivative and the band scan of a frame read as a bird's-eye view.

use criterion::{criterion_group, criterion_main, Criterion};

mod common;

fn lane_marks(c: &mut Criterion) {
    common::family(c, "lane_marks");
}

criterion_group!(benches, lane_marks);
criterion_main!(benches);
