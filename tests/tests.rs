//! thalweg's integration tests: one test binary (one link step), modules under `tests/it/`.

mod it;
