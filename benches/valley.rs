//! Benchmarks (criterion). Real tiles come from `THALWEG_DATA` (default `../shared/dem`).

use criterion::{Criterion, criterion_group, criterion_main};

fn benches(c: &mut Criterion) {
    let _ = c;
}

criterion_group!(group, benches);
criterion_main!(group);
