"""``tmt eval``: the paper's section-5 evaluation on a held-out benchmark (see ``docs/results.md``)."""
