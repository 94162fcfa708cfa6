"""Running Instance Image Goal Navigation episodes: metrics, runner, benchmarks, pictures."""
