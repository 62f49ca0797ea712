"""Speed benchmarks. Each module has ``main(argv) -> int``; ``benchmarks/*.py`` wrap them."""
