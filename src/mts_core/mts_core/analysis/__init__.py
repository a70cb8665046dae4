"""Analysis of runs: time series from bags, step-response metrics, report figures."""
