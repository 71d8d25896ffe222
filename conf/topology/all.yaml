# TOP_ll modes scored for every output type (topomask.metrics.evaluate(topology=...)):
# v1.1 = the official devkit (flawed 0.5 threshold), remapped = P(x) + 1[P(x) > 0.05] (the paper's
# ablation metric), fixed = our corrected AP (extension).
modes: [v1.1, remapped, fixed]
