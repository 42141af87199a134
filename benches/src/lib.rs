//! Benchmarks arrive with the benchmark issue.
