"""The baselines: ordinary smcbench submissions (spectral, Markov clustering, modularity)."""
