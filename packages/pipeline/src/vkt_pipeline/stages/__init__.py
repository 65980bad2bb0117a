"""One function per DVC stage: prepare -> pretrain -> fit_head -> evaluate -> aggregate -> report."""
