//! Scenario files, the run matrix of `thalweg compare`, and comparison tables.
