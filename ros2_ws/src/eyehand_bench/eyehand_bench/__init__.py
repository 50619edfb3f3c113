"""eyehand_bench: the benchmark suite, every figure a ratio against an anchor measured side by side in the same run."""
