"""The log-domain constant every HMM score in ``avdb.align`` shares (a leaf: imports nothing)."""

NEG_INF = -1e30   # log(0) in every HMM score of align/ (finite: sums and maxima stay defined)
