"""vkt_pipeline: one function per DVC stage (prepare, pretrain, fit_head, evaluate, aggregate, report), the
`vkt` command line, typed parameters and profiles, result records, LaTeX tables and figures."""
