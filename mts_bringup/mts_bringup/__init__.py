"""mts_bringup: the graph, the runner, experiments and the mts command line."""
