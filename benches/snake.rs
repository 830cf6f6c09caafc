//! The `snake` family on every backend in one run (see `benches/common`): the field (Sobel, edges, distances) and 32 contours
//! of 40 points evolved for 100 iterations in one dispatch.

use criterion::{criterion_group, criterion_main, Criterion};

mod common;

fn snake(c: &mut Criterion) {
    common::family(c, "snake");
}

criterion_group!(benches, snake);
criterion_main!(benches);
