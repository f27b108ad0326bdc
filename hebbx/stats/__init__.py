"""Statistics for hebbx result tables: summaries, two-sample t-tests, multiple-comparison
corrections, and the family-level analysis behind the paper's Scalability / Flexibility tables.

Pure functions over numpy arrays; nothing else from hebbx is imported.

The paper reports "mean +- STD" (sample std, ddof=1), two-sample t-tests with df = 358 / 718
for pooled groups (Student's pooled-variance test on 3 x 60 vs 3 x 60 and 6 x 60 vs 6 x 60
samples) and a Bonferroni correction over the comparisons of a family (alpha / m). Welch's
test is reported beside Student's because the groups' variances differ a lot in the paper.

Conventions:
- condition and method labels are normalised to ``str`` (swarm size 10 becomes "10");
- a hypothesis is rejected when the adjusted p-value is <= alpha (the paper writes p <= .../m);
- p-values are two-sided unless ``alternative`` says "greater" (H1: mean a > mean b) or
  "less"; confidence intervals are always two-sided at ``confidence``;
- mean-difference CIs: Student's pooled-variance interval and Welch's interval (the duals of
  the two tests); Hedges' g CI: the noncentral-t interval for delta (Steiger & Fouladi 1997:
  the noncentrality parameters whose noncentral t puts the observed Student t at the
  (1 + confidence) / 2 and (1 - confidence) / 2 quantiles, times sqrt(1/na + 1/nb)), its limits
  multiplied by Hedges' J like the point estimate (as R's effectsize does); where that
  inversion fails numerically, the normal approximation of Hedges & Olkin (1985),
  g +- z sqrt((na + nb) / (na nb) + g^2 / (2 (na + nb))), with a note.

One module per idea, every name importable from hebbx.stats:

    samples      describe (one sample), compare (two: Student's and Welch's t, effect sizes)
    corrections  bonferroni, holm
    groups       long-form data grouped as {group: {member: values}} (group_values)
    families     analyse_family and its parts (reference or best, pooled, aggregate)
    grids        analyse_grid (rows x columns, the best of a scope)
"""

from hebbx.stats.corrections import Correction, bonferroni, holm
from hebbx.stats.families import (
    AGGREGATE,
    FamilyResult,
    FamilyRule,
    PairTest,
    aggregate,
    analyse_family,
    analyse_grouped,
    best_alternative,
    pool,
)
from hebbx.stats.grids import GridResult, GridScope, analyse_grid
from hebbx.stats.groups import Grouped, group_values
from hebbx.stats.samples import (
    ALTERNATIVES,
    Alternative,
    Comparison,
    Summary,
    TestKind,
    TTest,
    compare,
    describe,
    hedges_g_interval,
)

__all__ = [
    "AGGREGATE",
    "ALTERNATIVES",
    "Alternative",
    "Comparison",
    "Correction",
    "FamilyResult",
    "FamilyRule",
    "GridResult",
    "GridScope",
    "Grouped",
    "PairTest",
    "Summary",
    "TTest",
    "TestKind",
    "aggregate",
    "analyse_family",
    "analyse_grid",
    "analyse_grouped",
    "best_alternative",
    "bonferroni",
    "compare",
    "describe",
    "group_values",
    "hedges_g_interval",
    "holm",
    "pool",
]
