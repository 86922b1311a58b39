"""The experiments on top of every other package: collection, the closed loop, the mission CLI, benchmarks."""
