"""Developer tools run by make targets: the benchmarks (``make bench``), the paper's
reproduction (``make reproduce``) and the studies beyond it (``make beyond``)."""
