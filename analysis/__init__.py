"""From session logs (or a tidy CSV) to findings: `study analyze PATH`, `study power PILOT`.

- `analysis.design`: the study design (conditions, tasks, limits, instruments, plan, profile)
  from the protocol the sessions recorded, or a CSV's contents
- `analysis.load`: `load(path, protocol=None) -> StudyData` (tidy table, design, problems);
  sessions through `study.log.SessionHistory`
- `analysis.robustness`: planning (and task-valid) success of every skill, one shared cache
- `analysis.within`, `analysis.preference`, `analysis.order`: the tests (Friedman, rm-ANOVA
  with sphericity corrections, Wilcoxon with Hodges-Lehmann, paired t, Holm; chi-square and the
  exact multinomial test; MixedLM with position, the condition x task confound)
- `analysis.stats`: `analyze(table, design)`: what the design and its analysis plan call for
- `analysis.apa`: paste-ready result strings
- `analysis.tables`: Tables I and II (display, integer counts, LaTeX)
- `analysis.figures`: PNG/PDF/SVG figures at column and page width
- `analysis.report`: `build_report(path, out=None, ...)` writes the report folder
- `analysis.power`: power of each primary test at each N, from a pilot

See docs/analysis.md.
"""
