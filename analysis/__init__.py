"""From session logs (or a tidy CSV) to findings: `study analyze PATH`.

- `analysis.load`: `load(path) -> StudyData` (tidy table, one row per participant x condition,
  plus the problems found)
- `analysis.robustness`: planning success of every skill in its task's test environments, cached
- `analysis.stats`: descriptives, Friedman, repeated-measures ANOVA, Wilcoxon + Holm, preference
  chi-square and exact multinomial tests, effect sizes and confidence intervals
- `analysis.tables`: Table I (participant x mode) and Table II (skill x mode)
- `analysis.figures`: matplotlib PNGs showing every participant and the summary
- `analysis.report`: `build_report(path, out=None, ...)` writes the report folder

See docs/analysis.md.
"""
